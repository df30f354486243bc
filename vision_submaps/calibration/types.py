"""Settings and results of the stereo calibration: the distortion models, the config, the per-camera and stereo
results and the corner coverage they report.

Frames and units: ``R``/``T`` of the rig map left-camera points into the right camera frame,
``p_right = R p_left + T``, with T in metres (the unit of the square size given by the user).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration.boards import BoardSpec
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import ConfigError

Array = NDArray[np.float64]

#: Distortion models: name -> (OpenCV calibration flags, number of coefficients written to the rig file).
DISTORTION_MODELS: dict[str, tuple[int, int]] = {
    "radtan5": (0, 5),  # k1 k2 p1 p2 k3
    "radtan4": (cv2.CALIB_FIX_K3, 4),  # k1 k2 p1 p2 (the EuRoC/Kalibr "radtan" model)
    "rational": (cv2.CALIB_RATIONAL_MODEL, 8),  # k1 k2 p1 p2 k3 k4 k5 k6
}


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of the stereo calibration (defaults measured on rendered boards, see docs/calibration.md)."""

    model: str = "radtan5"  # distortion model: radtan5 (k1 k2 p1 p2 k3), radtan4 (k3 = 0), rational (8 coefs)
    detector: Literal["sb", "classic"] = "classic"  # chessboard corner detector (ChArUco: CharucoDetector)
    refine: bool = True  # refine corners to the saddle point of the smoothed image (refine_saddle)
    stereo_mode: Literal["fix", "guess"] = "guess"  # stereo step: refine the intrinsics jointly, or fix them
    min_corners: int = 8  # fewest (common) corners for a view to be used, corners
    outlier_factor: float = 3.0  # a view is an outlier when its RMS > outlier_factor * median RMS ...
    outlier_min_px: float = 1.0  # ... and > outlier_min_px, pixels
    corner_outlier_factor: float = 3.0  # drop single corners with residual > this x RMS (0 = keep all)
    max_dropped_fraction: float = 0.3  # never drop more than this fraction of the views as outliers
    min_views: int = 3  # fewer usable stereo views is an error
    warn_views: int = 10  # fewer usable stereo views gives a warning
    coverage_grid: tuple[int, int] = (8, 6)  # cells (x, y) of the coverage check over the image
    min_coverage: float = 0.5  # warn when the fraction of grid cells holding a corner is below this
    min_border_coverage: float = 0.4  # warn when the fraction of the grid's border cells holding one is below

    def __post_init__(self) -> None:
        if self.model not in DISTORTION_MODELS:
            raise ConfigError(
                f"unknown distortion model '{self.model}' (choose from {', '.join(DISTORTION_MODELS)})"
            )
        if self.detector not in ("sb", "classic"):
            raise ConfigError(f"unknown chessboard detector '{self.detector}' (sb or classic)")
        if self.stereo_mode not in ("fix", "guess"):
            raise ConfigError(f"unknown stereo mode '{self.stereo_mode}' (fix or guess)")
        if self.min_views < 3:
            raise ConfigError(f"min_views must be >= 3, got {self.min_views}")
        if self.min_corners < 4:
            raise ConfigError(f"min_corners must be >= 4, got {self.min_corners}")


@dataclass(frozen=True)
class CameraCalibration:
    """Calibration of one camera.

    Attributes:
        K: (3, 3) camera matrix, pixels.
        dist: (k,) distortion coefficients in OpenCV order (k = 4, 5 or 8 by model).
        rms_px: overall reprojection RMS over the used views, pixels.
        per_view_rms_px: view name -> reprojection RMS of the views used in the final fit, pixels.
        used_views: names of the views used in the final fit.
        dropped_views: view name -> RMS (pixels) at the time the view was dropped as an outlier.
        std: parameter name (fx, fy, cx, cy, k1, ...) -> standard deviation from ``calibrateCameraExtended``
            (pixels for fx..cy, unitless for distortion).
        n_corners: corners used in the final fit.
    """

    K: Array
    dist: Array
    rms_px: float
    per_view_rms_px: dict[str, float]
    used_views: tuple[str, ...]
    dropped_views: dict[str, float]
    std: dict[str, float]
    n_corners: int


@dataclass(frozen=True)
class Coverage:
    """How much of one image the used corners cover.

    Attributes:
        cell_fraction: fraction of the cells of the coverage grid holding at least one corner.
        border_fraction: the same over the cells along the image border only (where distortion is largest).
        hull_fraction: area of the convex hull of all corners over the image area.
        counts: (gy, gx) int64 corners per grid cell (row y, column x).
    """

    cell_fraction: float
    border_fraction: float
    hull_fraction: float
    counts: NDArray[np.int64]


@dataclass(frozen=True)
class StereoCalibrationResult:
    """Everything the calibration produced: the rig and the figures of merit of the report.

    Attributes:
        rig: the calibrated stereo rig.
        board: the target used.
        config: the settings used.
        left, right: per-camera calibrations.
        stereo_rms_px: RMS of the stereo fit over both cameras, pixels.
        stereo_per_view_rms_px: view name -> (left RMS, right RMS) in the stereo fit, pixels.
        stereo_views: names of the views used by the stereo fit.
        stereo_dropped_views: view name -> RMS (pixels, both cameras) when dropped from the stereo fit.
        epipolar_median_px, epipolar_p95_px: median and 95th percentile over the stereo views' common corners
            of ``|y_left - y_right|`` after rectification, pixels (one difference per corner pair).
        epipolar_per_view_px: view name -> median rectified ``|y_left - y_right|`` of the view, pixels.
        coverage_left, coverage_right: corner coverage of each image.
        std_extrinsics: ``rx_deg, ry_deg, rz_deg`` (rotation vector of R), ``tx_m, ty_m, tz_m`` (T),
            ``baseline_m``: standard deviations of the stereo extrinsics with the intrinsics held fixed.
        detections: view name -> number of corners found (left, right); 0 when not found.
        image_size: (width, height), pixels.
        warnings: human-readable warnings (few views, weak coverage, ...).
        corners_left, corners_right: all corners used by the per-camera fits, (M, 2) pixels, for the
            coverage figure.
    """

    rig: StereoRig
    board: BoardSpec
    config: CalibrationConfig
    left: CameraCalibration
    right: CameraCalibration
    stereo_rms_px: float
    stereo_per_view_rms_px: dict[str, tuple[float, float]]
    stereo_views: tuple[str, ...]
    stereo_dropped_views: dict[str, float]
    epipolar_median_px: float
    epipolar_p95_px: float
    epipolar_per_view_px: dict[str, float]
    coverage_left: Coverage
    coverage_right: Coverage
    std_extrinsics: dict[str, float]
    detections: dict[str, tuple[int, int]]
    image_size: tuple[int, int]
    warnings: tuple[str, ...]
    corners_left: Array = field(repr=False)
    corners_right: Array = field(repr=False)
