"""Extremal regions grown at a grey level: the connected set of pixels beyond a level that contains a seed.

An extremal region (MSER's regions are the most stable of them) is the connected set of pixels brighter, or
darker, than a grey level. Given the level and one pixel of the region, the set is grown again by a flood fill
with a fixed range (4-neighbours, as MSER). :func:`remeasure_full_res` uses this to measure the regions that
MSER found on a reduced image again in the full image (``RegionConfig.full_res_regions``,
:mod:`vision_submaps.frontend.regions`); ``benchmarks/bench_region_tracking.py`` to grow a frame's regions again
in the next frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

_FLOOD_FLAGS = 4 | cv2.FLOODFILL_FIXED_RANGE | cv2.FLOODFILL_MASK_ONLY | (1 << 8)


def grow_at_level(
    grey: NDArray[np.uint8],
    seed: tuple[int, int],
    level: int,
    bright: bool,
    window: tuple[int, int, int, int],
) -> tuple[float, float, float, float, float, float, float] | None:
    """The extremal region of ``grey`` at grey level ``level`` that contains ``seed``: the connected set of
    pixels at least ``level`` (``bright``) or at most ``level`` (dark), 4-neighbours as MSER, grown by
    ``cv2.floodFill`` inside ``window`` = (x0, y0, x1, y1) (exclusive ends).

    Returns:
        ``(area, cx, cy, Σ_xx, Σ_xy, Σ_yy, mean grey)`` with the moment-ellipse convention of
        :func:`~vision_submaps.frontend.regions.detect_regions` (``Σ`` = 4 x the pixel covariance, a pixel a unit square); None when the seed
        is not beyond the level, or when the set reaches an edge of the window that is not the image's (it
        goes on outside the window).
    """
    h, w = grey.shape
    sx, sy = seed
    x0, y0, x1, y1 = window
    value = int(grey[sy, sx])
    if (value < level) if bright else (value > level):
        return None
    lo, up = (value - level, 255 - value) if bright else (value, level - value)
    roi = grey[y0:y1, x0:x1]
    mask = np.zeros((y1 - y0 + 2, x1 - x0 + 2), np.uint8)
    _, _, mask, (rx, ry, rw, rh) = cv2.floodFill(roi, mask, (sx - x0, sy - y0), 0, lo, up, _FLOOD_FLAGS)
    if (
        (rx == 0 and x0 > 0)
        or (ry == 0 and y0 > 0)
        or (rx + rw == x1 - x0 and x1 < w)
        or (ry + rh == y1 - y0 and y1 < h)
    ):
        return None
    m = mask[1 + ry : 1 + ry + rh, 1 + rx : 1 + rx + rw]
    mo = cv2.moments(m, binaryImage=True)
    a = mo["m00"]
    mean = cv2.mean(roi[ry : ry + rh, rx : rx + rw], mask=m)[0]
    sxx, syy, sxy = (
        4.0 * (mo["mu20"] / a + 1.0 / 12.0),
        4.0 * (mo["mu02"] / a + 1.0 / 12.0),
        4.0 * mo["mu11"] / a,
    )
    return a, x0 + rx + mo["m10"] / a, y0 + ry + mo["m01"] / a, sxx, sxy, syy, mean


def region_levels(
    image: NDArray[np.uint8], lists: Sequence[NDArray[np.int32]], bright: NDArray[np.bool_]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """The grey level of each region of ``image`` given by its point list (the least extreme grey of its
    pixels: the maximum for a dark region, the minimum for a bright one; the level at which
    :func:`grow_at_level` grows it again), its most extreme pixel (the first in the list on ties) and its box.

    Returns:
        ``(levels (N,), extreme (N, 2) x and y, box (N, 4) x_min, y_min, x_max, y_max)``, pixels of ``image``.
    """
    n = len(lists)
    lens = np.fromiter((len(r) for r in lists), dtype=np.int64, count=n)
    pts = np.concatenate(lists).reshape(-1, 2).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    seg = np.repeat(np.arange(n), lens)
    vals = image[pts[:, 1], pts[:, 0]].astype(np.int64)
    signed = np.where(bright[seg], -vals, vals)  # dark regions: pixels <= level; bright: >= level
    first = np.lexsort((np.arange(len(seg)), signed, seg))[starts]
    box = np.concatenate([np.minimum.reduceat(pts, starts), np.maximum.reduceat(pts, starts)], axis=1)
    return np.abs(np.maximum.reduceat(signed, starts)), pts[first], box


def remeasure_full_res(
    grey: NDArray[np.uint8],
    small: NDArray[np.uint8],
    lists: list[NDArray[np.int32]],
    bright: NDArray[np.bool_],
    coarse: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Each extremal region found on the reduced image ``small`` (its point list), measured again in ``grey``:
    :func:`grow_at_level` at the region's level, from the most extreme full-size pixel under its most extreme
    reduced pixel, in a window of its box widened by half its size on each side (at least 4 px). A region whose
    full-size set leaks out of the window or changes its area by more than a factor 2 keeps its measurement
    on the reduced image, ``coarse`` = (centres, ellipse matrices, areas, mean greys) in full-size pixels."""
    h, w = grey.shape
    sh, sw = small.shape
    fx, fy = w / sw, h / sh
    center, shape, area, mean_in = (v.copy() for v in coarse)
    if not lists:
        return center, shape, area, mean_in
    level, ext, box = region_levels(small, lists, bright)
    f = np.array([fx, fy])
    # The seed's block: the full-size pixels under the most extreme reduced pixel.
    b0 = (ext * f).astype(np.int64)
    b1 = np.minimum([w, h], np.ceil((ext + 1) * f).astype(np.int64))
    # The window: the region's box in full-size pixels, widened by half its size on each side (at least 4 px).
    pad = np.maximum(4, (0.5 * (box[:, 2:] - box[:, :2] + 1) * f).astype(np.int64))
    lo = np.maximum(0, (box[:, :2] * f).astype(np.int64) - pad)
    hi = np.minimum([w, h], np.ceil((box[:, 2:] + 1) * f).astype(np.int64) + pad)
    rows = zip(
        bright.tolist(), level.tolist(), b0.tolist(), b1.tolist(), lo.tolist(), hi.tolist(), strict=True
    )
    for k, (br, lev, (sx0, sy0), (sx1, sy1), (x0, y0), (x1, y1)) in enumerate(rows):
        block = grey[sy0:sy1, sx0:sx1]
        j = int(block.argmax() if br else block.argmin())
        grown = grow_at_level(
            grey, (sx0 + j % (sx1 - sx0), sy0 + j // (sx1 - sx0)), lev, br, (x0, y0, x1, y1)
        )
        if grown is None or not 0.5 * area[k] <= grown[0] <= 2.0 * area[k]:
            continue  # leaked out of the window, or not the same region
        a, cx, cy, sxx, sxy, syy, mean = grown
        center[k], shape[k], area[k], mean_in[k] = (cx, cy), ((sxx, sxy), (sxy, syy)), a, mean
    return center, shape, area, mean_in
