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
    pl = cv2.KeyPoint_convert(kl).astype(np.float64)
    pr = cv2.KeyPoint_convert(kr).astype(np.float64)
    li, ri = row_matches(pl, pr, dl, dr, cfg, row_tol_px, min_disparity_px, max_disparity_px)
    if li.size == 0:
        return StereoKeypoints.empty()
    unique = np.bincount(ri, minlength=len(kr))[ri] == 1  # a right corner claimed by two left ones: neither
    li, ri = li[unique], ri[unique]
    z = np.column_stack([pl[li, 0], pl[li, 1], pr[ri, 0]])
    return StereoKeypoints(z, np.ascontiguousarray(dl[li], dtype=np.uint8))


def row_matches(
    pl: NDArray[np.float64],
    pr: NDArray[np.float64],
    dl: NDArray[np.uint8],
    dr: NDArray[np.uint8],
    cfg: KeypointConfig,
    row_tol_px: float,
    min_disparity_px: float,
    max_disparity_px: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Each left corner's nearest right descriptor among the right corners it may pair with, by the ratio test.

    A right corner is a candidate of a left one when ``|v_l - v_r| <= row_tol_px`` and ``min_disparity_px <=
    u_l - u_r <= max_disparity_px``. A left corner keeps its candidate of least Hamming distance when that
    distance is at most ``cfg.max_hamming`` and, with two candidates or more, below ``cfg.ratio`` times the
    second least (a tie for the least never passes). This is what a brute-force k = 2 matcher with the
    candidate mask gives, computed only over the candidate pairs (a row band holds a few per cent of the
    corners) instead of over all of them.

    Args:
        pl, pr: (L, 2) and (R, 2) corner positions ``(u, v)``, pixels.
        dl, dr: (L, 32) and (R, 32) uint8 ORB descriptors.
        cfg: the distance and ratio thresholds.
        row_tol_px, min_disparity_px, max_disparity_px: the pairing constraints.

    Returns:
        (left indices (increasing), right indices) of the matches.
    """
    none = np.zeros(0, dtype=np.intp)
    order = np.argsort(pr[:, 1], kind="stable")
    vr = pr[order, 1]
    # Row bands found by bisection, a little wide; the exact constraints are tested on the pairs below.
    lo = np.searchsorted(vr, pl[:, 1] - row_tol_px - 1e-6, side="left")
    hi = np.searchsorted(vr, pl[:, 1] + row_tol_px + 1e-6, side="right")
    counts = hi - lo
    if counts.sum() == 0:
        return none, none
    qi = np.repeat(np.arange(pl.shape[0]), counts)
    offsets = np.arange(qi.size) - np.repeat(np.cumsum(counts) - counts, counts)
    tj = order[np.repeat(lo, counts) + offsets]
    disparity = pl[qi, 0] - pr[tj, 0]
    ok = (
        (np.abs(pl[qi, 1] - pr[tj, 1]) <= row_tol_px)
        & (disparity >= min_disparity_px)
        & (disparity <= max_disparity_px)
    )
    qi, tj = qi[ok], tj[ok]
    if qi.size == 0:
        return none, none
    dist = np.bitwise_count(np.bitwise_xor(dl[qi], dr[tj])).sum(axis=1, dtype=np.int64)
    srt = np.lexsort((dist, qi))  # by left corner, then distance
    qi, tj, dist = qi[srt], tj[srt], dist[srt]
    first = np.flatnonzero(np.r_[True, qi[1:] != qi[:-1]])
    n_cand = np.diff(np.r_[first, qi.size])
    d0 = dist[first]
    d1 = np.where(n_cand > 1, dist[np.minimum(first + 1, qi.size - 1)], 0)
    keep = (d0 <= cfg.max_hamming) & ((n_cand == 1) | (d0 < cfg.ratio * d1))
    return qi[first[keep]].astype(np.intp), tj[first[keep]].astype(np.intp)
