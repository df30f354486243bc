"""Virtual 2D range scans from dense stereo: the input of the free-space grid the area detector reads.

Region landmarks lie on textured surfaces and say little about where one can walk; a doorway has no landmark
on it. The free-space grid (:mod:`vision_submaps.areas.freespace`) gives the area detector that cue, from the
range scans made here, one per stereo pair in the camera frame.

:func:`range_scan`: dense disparity of the rectified pair at a reduced resolution (``cv2.StereoSGBM``,
``scale`` 4: 160x120 for 640x480), kept in a horizontal band of heights around the camera's
(``band_below_m``, ``band_above_m``; heights along the camera's image-down axis for a level camera, along the
floor's normal for a tilted one, see :class:`RangeScanner`). Per image column the nearest point of the band
(the third largest disparity of the column, robust to speckle) is the obstacle in that bearing: a virtual 2D
laser scan. The band must not reach the floor, or every column would end where the floor enters it (a camera
0.5 m above the floor sees it 0.6 m below from 0.8 m on). :class:`RangeScanner` therefore finds the floor in
the dense points (:func:`floor_distance`: the lowest surface whose points pile up at a single height, with
little seen beyond it) and keeps the band within ``surface_band_frac`` of the way down to it (the farthest
floor seen in the last ``surface_window`` scans, so a table top that hides the floor for a while does not move
the band). For the default 1.2 m camera height the floor is out of reach and the band is unchanged. The band
above is left as configured: level surfaces seen above a camera are as often shelf boards and door heads,
which are obstacles, as a ceiling within 1.1 m of it. A camera tilted by ``tilt_min_deg`` or more (found from
the floor, :func:`floor_tilt`, and steady over recent scans) has its heights measured along the floor's normal
and its scan points levelled onto the horizontal plane through it.

:class:`~vision_submaps.frontend.config.RangeScanConfig` holds the settings of the scans (the ``rangescan``
subsection of a run's ``frontend`` section).
"""

from __future__ import annotations

import functools
import logging
import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import InputError

from .config import RangeScanConfig

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DenseHeights:
    """Dense disparity of one rectified pair at the reduced resolution, with each pixel's height coordinate."""

    disparity_px: NDArray[np.float32]  # (h, w) disparity at the reduced scale, pixels (<= 0.5: none)
    height_m: NDArray[np.float32]  # (h, w) the point's coordinate along the image-down axis, metres
    focal_px: float  # focal length at the reduced scale, pixels
    cx_px: float  # principal point x at the reduced scale, pixels
    cy_px: float  # principal point y at the reduced scale, pixels
    baseline_m: float  # stereo baseline, metres
    tilt_rad: float = 0.0  # heights are along the image-down axis turned by this about the camera x axis

    @property
    def valid(self) -> NDArray[np.bool_]:
        """(h, w) pixels with a disparity."""
        return self.disparity_px > 0.5

    @property
    def down_cam(self) -> Array:
        """(3,) the direction the heights are measured along (downwards), camera frame."""
        return np.array([0.0, math.cos(self.tilt_rad), math.sin(self.tilt_rad)])

    @property
    def depth_m(self) -> NDArray[np.float64]:
        """(h, w) the points' depth z = f b / d, metres (meaningful where :attr:`valid`)."""
        return self.focal_px * self.baseline_m / np.maximum(self.disparity_px, 0.5).astype(np.float64)

    def tilted(self, tilt_rad: float) -> DenseHeights:
        """The same points with heights along the vertical of a camera tilted down by ``tilt_rad``.

        A camera looking down by t has the floor's downward normal at (0, cos t, sin t) in its frame, so a
        point's height below the camera is y cos t + z sin t.
        """
        if tilt_rad == self.tilt_rad:
            return self
        y = _image_down_heights(self.disparity_px, self.cy_px, self.baseline_m)
        h = (y * math.cos(tilt_rad) + self.depth_m * math.sin(tilt_rad)).astype(np.float32)
        return replace(self, height_m=h, tilt_rad=float(tilt_rad))


def _image_down_heights(disp: NDArray[np.float32], cy_px: float, baseline_m: float) -> NDArray[np.float32]:
    """Height coordinate of each pixel's point along the image-down axis: y = (v - cy) z / f = (v - cy) b / d."""
    rows = np.arange(disp.shape[0], dtype=np.float32)[:, None] - cy_px
    return (rows * baseline_m / np.maximum(disp, 0.5)).astype(np.float32, copy=False)


def dense_heights(
    left: NDArray[np.uint8], right: NDArray[np.uint8], rig: StereoRig, cfg: RangeScanConfig | None = None
) -> DenseHeights:
    """Dense disparity (``cv2.StereoSGBM`` at ``1 / cfg.scale`` resolution) and the heights of its points.

    Raises:
        InputError: the images are not two grey images of one size.
    """
    cfg = cfg or RangeScanConfig()
    if left.shape != right.shape or left.ndim != 2:
        raise InputError(
            "stereo pair", f"range scan needs two grey images of one size, got {left.shape} and {right.shape}"
        )
    s = int(cfg.scale)
    f = rig.focal_px / s
    cx = (rig.cx_px + 0.5) / s - 0.5
    cy = (rig.cy_px + 0.5) / s - 0.5
    b = rig.baseline_m
    size = (left.shape[1] // s, left.shape[0] // s)
    if s > 1:
        l_img = cv2.resize(left, size, interpolation=cv2.INTER_AREA)
        r_img = cv2.resize(right, size, interpolation=cv2.INTER_AREA)
    else:
        l_img, r_img = left, right
    n_disp = 16 * max(1, math.ceil(f * b / cfg.min_depth_m / 16.0))
    n_disp = min(n_disp, 16 * max(1, (size[0] // 2) // 16))
    disp = _matcher(n_disp, int(cfg.block_px)).compute(l_img, r_img).astype(np.float32) / 16.0
    return DenseHeights(disp, _image_down_heights(disp, cy, b), f, cx, cy, b)


#: :func:`floor_distance`: histogram bin width, the heights nearer the camera than any floor, the range of the
#: points that check a candidate, the share of them allowed beyond it, and the smallest share of the valid
#: points a level surface's (smoothed) bin holds.
_SURFACE_BIN_M = 0.02
_SURFACE_MIN_M = 0.15
_SURFACE_NEAR_M = 3.0
_SURFACE_BEYOND_FRAC = 0.15
_SURFACE_MIN_SHARE = 0.01
#: :func:`floor_tilt`: how much fuller the floor's bin must be at a tilt than level for the tilt to count.
_TILT_MIN_GAIN = 1.5
#: :meth:`RangeScanner.tilt_rad`: scans with a floor needed, and the largest spread of their tilts, degrees.
_TILT_MIN_SCANS = 10
_TILT_MAX_IQR_DEG = 4.0


def _smoothed_histogram(h: NDArray[np.float64], lo_m: float, hi_m: float) -> NDArray[np.float64]:
    """Counts of heights ``h`` in 2 cm bins from ``lo_m`` to ``hi_m``, smoothed by a 5-bin triangle."""
    n_bins = int(round((hi_m - lo_m) / _SURFACE_BIN_M))
    idx = np.floor((h - lo_m) / _SURFACE_BIN_M).astype(np.int64)
    counts = np.bincount(idx[(idx >= 0) & (idx < n_bins)], minlength=n_bins)
    return np.convolve(counts, np.array([1.0, 2.0, 3.0, 2.0, 1.0]) / 9.0, mode="same")


def floor_distance(dense: DenseHeights, max_m: float = 5.0) -> float:
    """The floor's distance below the camera in one pair, metres (NaN: not seen).

    A level surface puts all its points at one height coordinate, a wall spreads them over its rows. In the
    histogram of the valid points' heights (2 cm bins from ``-max_m`` to ``max_m``, smoothed over 5) a level
    surface is a local maximum holding at least 1 % of the points and three times the median non-empty bin.
    The floor candidate is the lowest such maximum below the camera. It is the floor only if nothing much is
    seen beyond it: of the points within 3 m below the camera, at most 15 % lie farther down than 1.1 times
    its distance plus 5 cm (depth noise). A table top hiding a floor that has no peak of its own fails this
    test on the floor seen around and under it. (The shares these thresholds separate, measured on the
    rendered worlds: docs/experiments/areas-docstrings.md.)

    Args:
        dense: the pair's :func:`dense_heights`.
        max_m: surfaces farther than this from the camera's height are not looked for, metres.
    """
    valid = dense.valid
    y = dense.height_m[valid].astype(np.float64)
    smooth = _smoothed_histogram(y, -max_m, max_m)
    centres = -max_m + (np.arange(smooth.size) + 0.5) * _SURFACE_BIN_M
    nonzero = smooth[smooth > 0]
    if nonzero.size == 0:
        return math.nan
    need = max(_SURFACE_MIN_SHARE * y.size, 3.0 * float(np.median(nonzero)))
    padded = np.r_[-1.0, smooth, -1.0]
    peak = (smooth >= need) & (smooth >= padded[:-2]) & (smooth >= padded[2:]) & (centres >= _SURFACE_MIN_M)
    if not peak.any():
        return math.nan
    dist = float(centres[peak].max())
    near = y[(dense.depth_m[valid] <= _SURFACE_NEAR_M) & (y >= _SURFACE_MIN_M)]
    beyond = float(np.mean(near > 1.1 * dist + 0.05)) if near.size else 0.0
    return dist if beyond <= _SURFACE_BEYOND_FRAC else math.nan


def floor_tilt(dense: DenseHeights, max_deg: float = 30.0) -> float:
    """The downward tilt of the camera that makes the floor level in one pair's dense points, radians.

    For each tilt t in [-max_deg, max_deg] (2° steps, then 0.5° around the best) the points' heights along
    (0, cos t, sin t) are histogrammed as in :func:`floor_distance`; the floor is level at the tilt whose
    largest bin below the camera is the fullest. That tilt is kept only if its bin holds at least 1.5 times
    the level camera's (tilt 0): at the wrong tilt a floor is smeared over many bins, while a level camera's
    best tilt gains a little by chance (measured on renders: docs/experiments/areas-docstrings.md).
    NaN when the chosen tilt's bin does not make a level surface (no floor in view).

    Args:
        dense: the pair's :func:`dense_heights` (heights along the image-down axis).
        max_deg: the largest tilt searched, degrees.
    """
    return _tilt_and_floor(dense, max_deg)[0]


def _tilt_and_floor(dense: DenseHeights, max_deg: float) -> tuple[float, float]:
    """:func:`floor_tilt` and the :func:`floor_distance` at that tilt (NaN, NaN: no floor), computed once."""
    valid = dense.valid
    if not np.any(valid):
        return math.nan, math.nan
    y = dense.height_m[valid].astype(np.float64)
    z = dense.depth_m[valid]
    near = z <= 2.0 * _SURFACE_NEAR_M
    step = max(1, int(near.sum()) // 3000)  # about 3000 points are enough to find the floor's tilt
    y, z = y[near][::step], z[near][::step]

    def peak(t: float) -> float:
        return float(_smoothed_histogram(y * math.cos(t) + z * math.sin(t), _SURFACE_MIN_M, 5.0).max())

    coarse = np.radians(np.arange(-max_deg, max_deg + 1e-9, 2.0))
    coarse_scores = [peak(t) for t in coarse]
    best = float(coarse[int(np.argmax(coarse_scores))])
    fine = best + np.radians(np.arange(-1.5, 1.5 + 1e-9, 0.5))
    scores = [peak(t) for t in fine]
    best = float(fine[int(np.argmax(scores))])
    at_zero = np.flatnonzero(np.abs(coarse) < 1e-12)  # the level score is on the coarse grid when it holds 0
    level = coarse_scores[int(at_zero[0])] if at_zero.size else peak(0.0)
    if max(scores) < _TILT_MIN_GAIN * level:
        best = 0.0  # no clearly better level than the image-down axis's
    floor = floor_distance(dense.tilted(best))
    return (best, floor) if math.isfinite(floor) else (math.nan, math.nan)


def band_scan(
    dense: DenseHeights, below_m: float, above_m: float, cfg: RangeScanConfig | None = None
) -> Array:
    """The virtual 2D range scan of :func:`range_scan` from a pair's dense points and a height band.

    Args:
        dense: the pair's :func:`dense_heights`.
        below_m: the band reaches this far below the camera's height, metres.
        above_m: and this far above it, metres.
        cfg: parameters (``max_range_m``).

    Returns:
        (M, 3) float64 points in the left camera frame, as :func:`range_scan`.
    """
    cfg = cfg or RangeScanConfig()
    disp, y = dense.disparity_px, dense.height_m
    valid = dense.valid
    if not np.any(valid):
        return np.zeros((0, 3))
    band = valid & (y >= -above_m) & (y <= below_m)
    d_band = np.where(band, disp, 0.0)
    k = min(3, d_band.shape[0])
    row = np.argpartition(d_band, d_band.shape[0] - k, axis=0)[d_band.shape[0] - k]
    d_col = d_band[row, np.arange(d_band.shape[1])]
    cols = np.flatnonzero(d_col > 0.5)
    if cols.size == 0:
        return np.zeros((0, 3))
    f = dense.focal_px
    z = f * dense.baseline_m / d_col[cols].astype(np.float64)
    x = (cols - dense.cx_px) * z / f
    if dense.tilt_rad == 0.0:  # level: the point at the camera's height, within max_range_m of depth
        keep = z <= cfg.max_range_m
        return np.stack([x[keep], np.zeros(int(keep.sum())), z[keep]], axis=1)
    # A tilted camera: the column's point, levelled onto the horizontal plane through the camera.
    pts = np.stack([x, (row[cols] - dense.cy_px) * z / f, z], axis=1)
    down = dense.down_cam
    pts -= (pts @ down)[:, None] * down[None, :]
    return pts[np.linalg.norm(pts, axis=1) <= cfg.max_range_m]


def range_scan(
    left: NDArray[np.uint8], right: NDArray[np.uint8], rig: StereoRig, cfg: RangeScanConfig | None = None
) -> Array:
    """Virtual 2D range scan of a rectified pair: the nearest point of the height band per image column.

    The band is the configured one (``band_below_m``, ``band_above_m``); :class:`RangeScanner` keeps it off
    the floor over a sequence.

    Args:
        left: (H, W) uint8 rectified left image.
        right: (H, W) uint8 rectified right image.
        rig: the rectified rig (``focal_px``, ``cx_px``, ``cy_px``, ``baseline_m``).
        cfg: parameters.

    Returns:
        (M, 3) float64 points in the left camera frame, metres, ordered by image column (left to right);
        their y is the band point's height coordinate (image-down axis). Columns without a valid disparity
        in the band are left out; a flat image gives (0, 3).
    """
    cfg = cfg or RangeScanConfig()
    return band_scan(dense_heights(left, right, rig, cfg), cfg.band_below_m, cfg.band_above_m, cfg)


class RangeScanner:
    """Range scans of a sequence's pairs with the height band kept off the floor, for a level or tilted camera.

    Each pair's floor distance (:func:`floor_distance`) is kept for the last ``cfg.surface_window``
    scans, and the farthest counts: the floor is the lowest level surface, and a table top or bed close in
    front of the camera can hide it for a few scans. The band then reaches at most ``cfg.surface_band_frac``
    of the way down to it (never more than the configured ``band_below_m``; ``band_above_m`` is used as it
    is, see the module docstring). Until a floor has been seen the configured band is used: a floor that is
    not seen is not in the band either.

    A camera mounted looking down (or up) has its image-down axis off the vertical, so a band along that axis
    reaches the floor ahead of it (at 20° from about 1.6 m on). Each scan also finds the tilt that makes the
    floor level (:func:`floor_tilt`); when the recent tilts agree on one of at least ``tilt_min_deg``
    (:meth:`tilt_rad`), heights are measured along the floor's normal and the scan points are levelled onto
    the horizontal plane through the camera. Otherwise the camera is taken as level: its scans are exactly
    those of the image-down band.

    Args:
        rig: the rectified rig.
        cfg: parameters.
    """

    def __init__(self, rig: StereoRig, cfg: RangeScanConfig | None = None) -> None:
        self.rig = rig
        self.cfg = cfg or RangeScanConfig()
        # Per scan: the floor's distance below the camera's height, metres (NaN: not seen).
        self._floor: deque[float] = deque(maxlen=int(self.cfg.surface_window))
        # Per scan: the tilt that makes the floor level, radians (NaN: no floor).
        self._tilt: deque[float] = deque(maxlen=int(self.cfg.surface_window))
        self._logged_below_m = float(self.cfg.band_below_m)  # the band last reported in the log

    def tilt_rad(self) -> float:
        """The camera's downward tilt the scans use, radians.

        The median of the last ``surface_window`` scans' :func:`floor_tilt`, when at least 10 of them found a
        floor and their interquartile range is within 4° (a mounting tilt is steady; the chance tilts of a
        level camera with a distant or poorly seen floor scatter over tens of degrees). 0 (level) otherwise,
        and when the median is below ``tilt_min_deg``.
        """
        seen = np.array([t for t in self._tilt if math.isfinite(t)])
        if seen.size < _TILT_MIN_SCANS:
            return 0.0
        q25, tilt, q75 = np.percentile(seen, [25.0, 50.0, 75.0])
        if q75 - q25 > math.radians(_TILT_MAX_IQR_DEG) or abs(tilt) < math.radians(self.cfg.tilt_min_deg):
            return 0.0
        return float(tilt)

    def floor_m(self) -> float:
        """The farthest floor of the last ``surface_window`` scans below the camera, metres (NaN: none)."""
        return max((d for d in self._floor if math.isfinite(d)), default=math.nan)

    def band_m(self) -> tuple[float, float]:
        """The band the next scan uses: (metres below, metres above the camera's height)."""
        cfg = self.cfg
        floor = self.floor_m()
        below = float(cfg.band_below_m)
        if math.isfinite(floor):
            below = min(below, cfg.surface_band_frac * floor)
        return below, float(cfg.band_above_m)

    def scan(self, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> Array:
        """The pair's range scan (as :func:`range_scan`), after updating the floor estimate."""
        dense = dense_heights(left, right, self.rig, self.cfg)
        tilt, floor_at_tilt = _tilt_and_floor(dense, self.cfg.tilt_max_deg)
        self._tilt.append(tilt)
        used = self.tilt_rad()
        dense = dense.tilted(used)
        # The floor at the tilt used; floor_tilt measured it already when it chose the same tilt (a level camera).
        self._floor.append(floor_at_tilt if used == tilt else floor_distance(dense))
        below, above = self.band_m()
        if abs(below - self._logged_below_m) > 0.05:
            floor = self.floor_m()
            seen = f"floor {floor:.2f} m below the camera" if math.isfinite(floor) else "no floor seen lately"
            logger.info("free space: %s, the scan band reaches %.2f m down", seen, below)
            self._logged_below_m = below
        return band_scan(dense, below, above, self.cfg)


@functools.lru_cache(maxsize=4)
def _matcher(n_disp: int, block_px: int) -> Any:
    """The dense matcher of :func:`range_scan` (built once per disparity range and block size)."""
    return cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=n_disp,
        blockSize=block_px,
        P1=8 * block_px * block_px,
        P2=32 * block_px * block_px,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=50,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
