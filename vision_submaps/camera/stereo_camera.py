"""The rectified stereo camera every stage works with: one pinhole model for both images and a baseline.

The front end triangulates with it, the EKF projects landmarks with it, the free-space scanner back-projects
dense disparities with it. It is built once from a rectified :class:`~vision_submaps.camera.rig.StereoRig`
(:meth:`StereoCamera.from_rig`) or written out directly in tests and benchmarks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vision_submaps.core.errors import CalibrationError

if TYPE_CHECKING:
    from .rig import StereoRig


@dataclass(frozen=True)
class StereoCamera:
    """Rectified stereo intrinsics (the left camera's, shared by the right one), pixels and metres.

    Attributes:
        fx_px: horizontal focal length of the rectified images, pixels.
        fy_px: vertical focal length, pixels (equal to ``fx_px`` for rigs rectified by OpenCV).
        cx_px: principal point x of the rectified left image, pixels.
        cy_px: principal point y, pixels.
        baseline_m: distance between the rectified optical centres (right camera at +x), metres (> 0).
        width_px: image width, pixels (visibility tests).
        height_px: image height, pixels.
    """

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    baseline_m: float
    width_px: int
    height_px: int

    def __post_init__(self) -> None:
        vals = {"fx_px": self.fx_px, "fy_px": self.fy_px, "cx_px": self.cx_px, "cy_px": self.cy_px,
                "baseline_m": self.baseline_m}  # fmt: skip
        for name, val in vals.items():
            if not np.isfinite(val):
                raise CalibrationError("rig", f"{name} is not finite ({val})")
        if self.fx_px <= 0.0 or self.fy_px <= 0.0:
            raise CalibrationError("rig", f"focal lengths must be > 0 (fx={self.fx_px}, fy={self.fy_px})")
        if self.baseline_m <= 0.0:
            raise CalibrationError("rig", f"baseline must be > 0 m, got {self.baseline_m}")
        if self.width_px <= 0 or self.height_px <= 0:
            raise CalibrationError("rig", f"image size {self.width_px}x{self.height_px} must be positive")

    @property
    def focal_px(self) -> float:
        """The focal length of the projection model of the map (``fx_px``), pixels."""
        return self.fx_px

    @property
    def horizontal_fov_rad(self) -> float:
        """The horizontal field of view of the rectified left image, radians."""
        return 2.0 * math.atan(0.5 * self.width_px / self.fx_px)

    @staticmethod
    def from_rig(rig: StereoRig | StereoCamera) -> StereoCamera:
        """The rectified camera of a rig (its rectified properties); a ``StereoCamera`` is returned as is."""
        if isinstance(rig, StereoCamera):
            return rig
        width, height = rig.image_size
        fx = float(rig.focal_px)
        fy = float(np.asarray(rig.K_rect)[1, 1])
        return StereoCamera(
            fx, fy, float(rig.cx_px), float(rig.cy_px), abs(float(rig.baseline_m)), int(width), int(height)
        )
