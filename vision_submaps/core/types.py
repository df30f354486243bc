"""Small frozen dataclasses exchanged between pipeline stages (numpy arrays, documented shape/unit/frame).

Defined here, not in the producing stage, so that stages never import each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class StereoLandmarks:
    """The region landmarks of one rectified stereo pair, matched left-right and triangulated.

    N landmarks; every array's first axis is N. Pixel coordinates are in the rectified left image.

    Attributes:
        center_px: (N, 2) float64, ellipse centre (x, y) in the left image, pixels.
        shape_px2: (N, 2, 2) float64, ellipse second-moment matrix Σ in pixels²; the region is
            ``{x : (x - c)^T Σ^-1 (x - c) <= 1}`` scaled so that ``major_px = sqrt(max eig Σ)``.
        major_px: (N,) float64, semi-major axis length, pixels.
        minor_px: (N,) float64, semi-minor axis length, pixels.
        angle_deg: (N,) float64, angle of the major axis from the image x axis, degrees, in (-90, 90].
        disparity_px: (N,) float64, sub-pixel disparity x_left - x_right (> 0), pixels.
        right_center_px: (N, 2) float64, matched region centre in the right image, pixels.
        point_cam_m: (N, 3) float64, triangulated point in the rectified left camera frame, metres.
        point_cov_m2: (N, 3, 3) float64, covariance of ``point_cam_m`` propagated from pixel noise, m².
        descriptor: (N, D) float32, RootSIFT descriptor of the affine-normalised left region (L2 unit norm).
        quality: (N,) float64, match quality in [0, 1] (1 = best), used to rank and filter.
    """

    center_px: NDArray[np.float64]
    shape_px2: NDArray[np.float64]
    major_px: NDArray[np.float64]
    minor_px: NDArray[np.float64]
    angle_deg: NDArray[np.float64]
    disparity_px: NDArray[np.float64]
    right_center_px: NDArray[np.float64]
    point_cam_m: NDArray[np.float64]
    point_cov_m2: NDArray[np.float64]
    descriptor: NDArray[np.float32]
    quality: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.center_px.shape[0])

    @staticmethod
    def empty(descriptor_dim: int = 128) -> StereoLandmarks:
        """A frame with no landmarks (flat or black images)."""
        z = np.zeros((0,), dtype=np.float64)
        return StereoLandmarks(
            center_px=np.zeros((0, 2)),
            shape_px2=np.zeros((0, 2, 2)),
            major_px=z,
            minor_px=z.copy(),
            angle_deg=z.copy(),
            disparity_px=z.copy(),
            right_center_px=np.zeros((0, 2)),
            point_cam_m=np.zeros((0, 3)),
            point_cov_m2=np.zeros((0, 3, 3)),
            descriptor=np.zeros((0, descriptor_dim), dtype=np.float32),
            quality=z.copy(),
        )

    def subset(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> StereoLandmarks:
        """The landmarks selected by an integer index or boolean mask."""
        return StereoLandmarks(
            **{name: getattr(self, name)[index] for name in self.__dataclass_fields__}  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class StereoKeypoints:
    """Corner keypoints of one rectified stereo pair, matched left-right along the rows (the odometry's extra
    evidence where region landmarks are few; never map landmarks). N keypoints; every array's first axis is N.

    Attributes:
        z_px: (N, 3) float64, ``(u_left, v, u_right)`` pixels (``v`` from the left image).
        descriptor: (N, 32) uint8, ORB binary descriptor of the left keypoint.
    """

    z_px: NDArray[np.float64]
    descriptor: NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.z_px.shape[0])

    @staticmethod
    def empty() -> StereoKeypoints:
        """A pair without keypoints."""
        return StereoKeypoints(np.zeros((0, 3)), np.zeros((0, 32), dtype=np.uint8))


@dataclass(frozen=True)
class Thumbnail:
    """A small copy of a rectified left image: the odometry's whole-image evidence of a turn
    (:mod:`vision_submaps.mapping.compass`).

    Attributes:
        image: (h, w) uint8 grey levels of the contrast-normalised left image, area-averaged to
            ``THUMBNAIL_WIDTH_PX`` columns (19 kB at 160 x 120; the alignment smooths it).
        scale_x: ``w / W`` of the full image (pixel ``u`` of the full image is ``(u + 0.5) scale_x - 0.5`` here).
        scale_y: ``h / H``.
    """

    image: NDArray[np.uint8]
    scale_x: float
    scale_y: float


#: Columns of a :class:`Thumbnail`: 160 px resolves about 0.5° at a 77° field of view, and one alignment of
#: two thumbnails costs well under a millisecond.
THUMBNAIL_WIDTH_PX = 160
