"""Corner keypoints of a stereo pair: the odometry's extra evidence where region landmarks are few.

On plain walls a pair may keep a dozen region landmarks: too few for the frame-to-frame odometry (which needs
12 matches), so the EKF prediction falls back to constant velocity and a turn is never recovered. The same
images still hold corners (floor-tile joints, skirting, door frames, poster edges) that are not extremal
regions. :func:`stereo_keypoints` finds them with ORB (FAST corners, oriented BRIEF descriptors; Rublee et al.
2011), at most ``n_features`` per image, and matches each left corner to the right one of the nearest
descriptor among those on the same row (``row_tol_px``) within the disparity range, with Lowe's ratio test and
one left corner per right corner. They serve only the odometry
(:func:`vision_submaps.mapping.odometry.estimate_relative_pose_keypoints`); the map and the covisibility graph
keep region landmarks as their nodes.

:class:`vision_submaps.frontend.stereo.StereoFrontend` computes them for a pair when the previous pair gave
fewer than ``below_landmarks`` stereo landmarks, so rich scenes pay nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError
from vision_submaps.core.types import StereoKeypoints


@dataclass(frozen=True)
class KeypointConfig:
    """Corner keypoints for the odometry (:mod:`vision_submaps.frontend.keypoints`)."""

    # A pair gets keypoints when the previous one gave fewer stereo landmarks (0: never): 5x the odometry's
    # 12 matches, since only part of a frame's landmarks are found again in the next.
    below_landmarks: int = 60
    n_features: int = 1000  # ORB corners per image at most
    fast_threshold: int = 20  # FAST corner threshold, grey levels (of the contrast-normalised image)
    ratio: float = 0.8  # Lowe ratio between the best and second-best Hamming distance on the row
    max_hamming: int = 64  # largest Hamming distance of a stereo match (of 256 bits)

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset({"fast_threshold", "max_hamming"})

    def __post_init__(self) -> None:
        if self.below_landmarks < 0 or self.n_features < 10 or not 1 <= self.fast_threshold <= 255:
            raise ConfigError(
                "keypoint config: need below_landmarks >= 0, n_features >= 10, fast_threshold in [1, 255]"
            )
        if not 0.0 < self.ratio <= 1.0 or not 0 < self.max_hamming <= 256:
            raise ConfigError("keypoint config: need ratio in (0, 1] and max_hamming in (0, 256]")


def _orb(cfg: KeypointConfig) -> cv2.ORB:
    return cv2.ORB_create(nfeatures=cfg.n_features, fastThreshold=cfg.fast_threshold)


def stereo_keypoints(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    cfg: KeypointConfig,
    row_tol_px: float,
    min_disparity_px: float,
    max_disparity_px: float,
) -> StereoKeypoints:
    """ORB corners of a rectified pair matched along the rows (module docstring).

    Args:
        left, right: the rectified grey images of the pair.
        cfg: keypoint settings.
        row_tol_px: largest |v_left - v_right|, pixels.
        min_disparity_px, max_disparity_px: the disparity range, pixels.
    """
    orb = _orb(cfg)
    kl, dl = orb.detectAndCompute(left, None)
    kr, dr = orb.detectAndCompute(right, None)
    if dl is None or dr is None or len(kl) < 2 or len(kr) < 2:
        return StereoKeypoints.empty()
    pl = np.array([k.pt for k in kl], dtype=np.float64)
    pr = np.array([k.pt for k in kr], dtype=np.float64)
    disparity = pl[:, 0, None] - pr[None, :, 0]
    allowed = (
        (np.abs(pl[:, 1, None] - pr[None, :, 1]) <= row_tol_px)
        & (disparity >= min_disparity_px)
        & (disparity <= max_disparity_px)
    )
    matches = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(dl, dr, k=2, mask=allowed.astype(np.uint8))
    il, ir = [], []
    for m in matches:
        if not m or m[0].distance > cfg.max_hamming:
            continue
        if len(m) == 1 or m[0].distance < cfg.ratio * m[1].distance:
            il.append(m[0].queryIdx)
            ir.append(m[0].trainIdx)
    if not il:
        return StereoKeypoints.empty()
    li, ri = np.asarray(il, dtype=np.intp), np.asarray(ir, dtype=np.intp)
    unique = np.bincount(ri, minlength=len(kr))[ri] == 1  # a right corner claimed by two left ones: neither
    li, ri = li[unique], ri[unique]
    z = np.column_stack([pl[li, 0], pl[li, 1], pr[ri, 0]])
    return StereoKeypoints(z, np.ascontiguousarray(dl[li], dtype=np.uint8))
