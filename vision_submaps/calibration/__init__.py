"""Stereo calibration from chessboard or ChArUco image pairs."""

from vision_submaps.calibration.boards import (
    BoardDetection,
    BoardSpec,
    CharucoSpec,
    ChessboardSpec,
    detect_board,
    refine_saddle,
    suggest_chessboard_size,
)
from vision_submaps.calibration.images import ImagePair, find_image_pairs, load_pairs
from vision_submaps.calibration.quality import coverage, rectified_epipolar_errors
from vision_submaps.calibration.report import (
    compare_with_plain,
    plain_opencv_calibration,
    report_dict,
    write_report,
)
from vision_submaps.calibration.solve import (
    calibrate_folder,
    calibrate_from_detections,
    detect_pairs,
    note_missing_boards,
)
from vision_submaps.calibration.types import (
    DISTORTION_MODELS,
    CalibrationConfig,
    CameraCalibration,
    Coverage,
    StereoCalibrationResult,
)

__all__ = [
    "DISTORTION_MODELS",
    "BoardDetection",
    "BoardSpec",
    "CalibrationConfig",
    "CameraCalibration",
    "CharucoSpec",
    "ChessboardSpec",
    "Coverage",
    "ImagePair",
    "StereoCalibrationResult",
    "calibrate_folder",
    "calibrate_from_detections",
    "compare_with_plain",
    "coverage",
    "detect_board",
    "detect_pairs",
    "find_image_pairs",
    "load_pairs",
    "note_missing_boards",
    "plain_opencv_calibration",
    "rectified_epipolar_errors",
    "refine_saddle",
    "report_dict",
    "suggest_chessboard_size",
    "write_report",
]
