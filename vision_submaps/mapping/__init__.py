"""EKF local map: stereo observation model, visual-odometry prior, data association, landmark ids."""
