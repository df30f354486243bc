"""Stereo image sequences: ``open_sequence`` and one reader per layout (EuRoC, KITTI, the project's)."""
