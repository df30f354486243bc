"""Stereo calibration from chessboard or ChArUco image pairs."""
