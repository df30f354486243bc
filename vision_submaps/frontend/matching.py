"""Stereo matching of region landmarks on a rectified pair, with sub-pixel disparity.

Matching (:func:`match_regions`): a left/right pair is a candidate when the centres lie on the same rows
(``|Δv| <= row_tol_px``), the disparity lies in ``[min_disparity_px, max_disparity_px]``, both regions have the
same polarity, similar vertical extent (a rectified pair maps a surface patch by a horizontal shear and
stretch only, so the vertical extent is preserved) and similar area (:func:`candidate_pairs`). Among
candidates, descriptor distance with Lowe's ratio test and a mutual-nearest check picks the match
(:func:`ratio_and_mutual`). Sub-pixel disparity is refined by Gaussian-weighted NCC along the row with a
parabola fit (``refine="ncc"``, :func:`ncc_refine`) or taken from the region centroids (``refine="centroid"``);
docs/frontend.md compares them on Middlebury. :func:`pair_keypoints` matches a pair's corner keypoints along
the rows under the same row tolerance and disparity range (:mod:`vision_submaps.frontend.keypoints`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.types import StereoKeypoints

from .config import StereoConfig
from .ellipses import ellipse_axes
from .keypoints import stereo_keypoints
from .regions import EllipseRegions

#: Starts the NCC refinement of some matches elsewhere, from their (M, 2) left centres, (M, 2, 2) ellipses and
#: (M,) centroid disparities; returns a function that waits for ((M,) disparities, (M,) peak NCC).
RefineElsewhere = Callable[
    [NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    Callable[[], tuple[NDArray[np.float64], NDArray[np.float64]]],
]


@dataclass(frozen=True)
class StereoMatches:
    """Left/right region correspondences of one rectified pair. M matches.

    Attributes:
        left_index: (M,) intp index into the left regions.
        right_index: (M,) intp index into the right regions.
        disparity_px: (M,) float64 sub-pixel disparity, pixels.
        descriptor_dist: (M,) float64 L2 distance of the descriptors.
        ratio: (M,) float64 best / second-best descriptor distance (0 when there was no second candidate).
        ncc: (M,) float64 peak NCC of the refinement (nan with ``refine="centroid"``).
    """

    left_index: NDArray[np.intp]
    right_index: NDArray[np.intp]
    disparity_px: NDArray[np.float64]
    descriptor_dist: NDArray[np.float64]
    ratio: NDArray[np.float64]
    ncc: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.left_index.shape[0])

    def subset(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> StereoMatches:
        """The matches selected by an integer index or boolean mask."""
        return StereoMatches(
            **{name: getattr(self, name)[index] for name in self.__dataclass_fields__}  # type: ignore[arg-type]
        )


def descriptor_distances(desc_a: NDArray[np.float32], desc_b: NDArray[np.float32]) -> NDArray[np.float64]:
    """(Na, Nb) L2 distances of unit-norm descriptors (float32 products, enough for ranking), as float64."""
    a, b = np.asarray(desc_a, np.float32), np.asarray(desc_b, np.float32)
    d2 = np.sum(a * a, 1)[:, None] + np.sum(b * b, 1)[None, :] - 2.0 * (a @ b.T)
    return np.sqrt(np.maximum(d2, 0.0)).astype(np.float64)


def ratio_and_mutual(
    dist: NDArray[np.float64],
    valid: NDArray[np.bool_],
    center_b: NDArray[np.float64],
    minor_b: NDArray[np.float64],
    max_dist: float,
    ratio: float,
    mutual: bool,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """Nearest-neighbour matching with ratio test (second best among regions distinct from the best) and
    optional mutual check; returns (ia, ib, best distance, ratio)."""
    na, nb = dist.shape
    empty = np.zeros((0,), dtype=np.intp)
    if na == 0 or nb == 0:
        return empty, empty, np.zeros((0,)), np.zeros((0,))
    dm = np.where(valid, dist, np.inf)
    best = np.argmin(dm, axis=1)
    rows = np.arange(na)
    d1 = dm[rows, best]
    # Nested or overlapping regions of the other image describe the same structure: they are not rivals for
    # the ratio test. A candidate counts as "second" only if its centre is away from the best one's.
    sep = np.sum((center_b[None, :, :] - center_b[best][:, None, :]) ** 2, axis=2)
    far = sep > np.maximum(minor_b[best], 2.0)[:, None] ** 2
    d2 = np.min(np.where(far, dm, np.inf), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(np.isfinite(d2), d1 / np.maximum(d2, 1e-12), 0.0)
    ok = np.isfinite(d1) & (d1 <= max_dist) & (r < ratio)
    if mutual:
        back = np.argmin(dm, axis=0)
        ok &= back[best] == rows
    ia = rows[ok].astype(np.intp)
    return ia, best[ok].astype(np.intp), d1[ok], r[ok]


def ncc_refine(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    center_l: NDArray[np.float64],
    shape_l: NDArray[np.float64],
    disparity0: NDArray[np.float64],
    cfg: StereoConfig,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sub-pixel disparity by Gaussian-weighted NCC along the row around ``disparity0``, parabola fit.

    The left window is sampled on a ``g x g`` grid centred on the (sub-pixel) region centre (cells 1 px apart,
    up to ``ncc_max_cell_px`` for large regions), weighted by a Gaussian of covariance
    ``(ncc_window_scale)² Σ``; the right window is the same grid shifted left by
    ``d`` for ``d = d0 + k/2`` (half-pixel steps, bilinear). The disparity is the parabola vertex through the
    best score and its neighbours.

    Returns:
        ((M,) refined disparity, (M,) peak NCC); ``nan`` disparity where the peak lies on the search border.
    """
    m = center_l.shape[0]
    if m == 0:
        return np.zeros((0,)), np.zeros((0,))
    g = cfg.ncc_grid
    step = 0.5
    n_shift = int(round(cfg.ncc_search_px / step))
    shifts = np.arange(-n_shift, n_shift + 1) * step  # (S,)
    xs, ys, w = _ncc_window_grid(center_l, shape_l, g, cfg.ncc_window_scale, cfg.ncc_max_cell_px)
    lw = _left_windows(left, xs, ys)
    rw = _right_windows(right, xs, ys, disparity0, shifts)
    ncc = _window_ncc(w, lw, rw)
    return _parabola_peak(ncc, disparity0, shifts, step)


def _ncc_window_grid(
    center_l: NDArray[np.float64],
    shape_l: NDArray[np.float64],
    g: int,
    window_scale: float,
    max_cell_px: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The left windows of :func:`ncc_refine`: (M, g, g) sample x and y, pixels, and (M, g, g) Gaussian weights
    (summing to 1 per window) of covariance ``window_scale² Σ``, cells at most ``max_cell_px`` apart."""
    m = center_l.shape[0]
    half = (g - 1) / 2.0
    sw = (window_scale**2) * shape_l  # Gaussian window covariance Σ_w = s² Σ, pixels²
    # The grid spans ±2.5 σ of the window along x and y; cells are 1 px apart for small regions and
    # stretched for large ones (bilinear sampling), so that the region's boundary always lies inside.
    sx = np.clip(2.5 * np.sqrt(sw[:, 0, 0]) / half, 1.0, max_cell_px)
    sy = np.clip(2.5 * np.sqrt(sw[:, 1, 1]) / half, 1.0, max_cell_px)
    off = np.arange(g, dtype=np.float64) - half
    ox = off[None, None, :] * sx[:, None, None]  # (M, 1, g)
    oy = off[None, :, None] * sy[:, None, None]  # (M, g, 1)
    det = sw[:, 0, 0] * sw[:, 1, 1] - sw[:, 0, 1] ** 2
    ia, ib, ic = sw[:, 1, 1] / det, -sw[:, 0, 1] / det, sw[:, 0, 0] / det
    q = ia[:, None, None] * ox**2 + 2 * ib[:, None, None] * ox * oy + ic[:, None, None] * oy**2
    w = np.exp(-0.5 * q)  # (M, g, g)
    w /= np.sum(w, axis=(1, 2), keepdims=True)
    ox, oy = np.broadcast_to(ox, (m, g, g)), np.broadcast_to(oy, (m, g, g))
    xs = center_l[:, 0, None, None] + ox  # (M, g, g)
    ys = center_l[:, 1, None, None] + oy
    return xs, ys, w


def _left_windows(
    left: NDArray[np.uint8], xs: NDArray[np.float64], ys: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(M, g, g) left-image samples at the (M, g, g) window grid ``xs``, ``ys`` (bilinear)."""
    m, g = xs.shape[0], xs.shape[1]
    lmap_x, lmap_y = xs.reshape(m * g, g).astype(np.float32), ys.reshape(m * g, g).astype(np.float32)
    lw = cv2.remap(left, lmap_x, lmap_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return lw.astype(np.float64).reshape(m, g, g)


def _right_windows(
    right: NDArray[np.uint8],
    xs: NDArray[np.float64],
    ys: NDArray[np.float64],
    disparity0: NDArray[np.float64],
    shifts: NDArray[np.floating[Any]],
) -> NDArray[np.uint8]:
    """(M*S, g*g) uint8 right windows: row ``m*S + k`` is window ``m`` shifted left by ``disparity0[m] +
    shifts[k]``, flattened like the left window (bilinear)."""
    m, g = xs.shape[0], xs.shape[1]
    # Right windows for every shift, one remap on a (M*S, g*g) map: rw[m, k] is window m at shift k,
    # flattened like the left window. Maps computed in float64 and rounded once to float32.
    ns, gg = shifts.size, g * g
    rmap_x = np.empty((m, ns, gg), dtype=np.float32)
    np.subtract(xs.reshape(m, 1, gg), (disparity0[:, None] + shifts[None, :])[:, :, None], out=rmap_x)
    rmap_y = np.empty((m, ns, gg), dtype=np.float32)
    rmap_y[...] = ys.reshape(m, 1, gg)
    rw = np.empty((m * ns, gg), dtype=np.uint8)
    rows_max = 32767  # cv2.remap maps have fewer than 2^15 rows
    for r0 in range(0, m * ns, rows_max):
        r1 = min(m * ns, r0 + rows_max)
        rw[r0:r1] = cv2.remap(
            right, rmap_x.reshape(m * ns, gg)[r0:r1], rmap_y.reshape(m * ns, gg)[r0:r1], cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )  # fmt: skip
    return rw


def _window_ncc(
    w: NDArray[np.float64], lw: NDArray[np.float64], rw: NDArray[np.uint8]
) -> NDArray[np.float64]:
    """(M, S) weighted NCC of the (M, g, g) left windows ``lw`` with their S shifted right windows ``rw``
    ((M*S, g*g)), weights ``w`` ((M, g, g))."""
    m = w.shape[0]
    gg = w.shape[1] * w.shape[2]
    ns = rw.shape[0] // m
    # Weighted moments as batched products (the weights sum to 1). The right samples are taken relative to the
    # left window's mean, so Σ w r'² - (Σ w r')² does not cancel on bright windows.
    wf = w.reshape(m, gg)
    lmean = np.sum(wf * lw.reshape(m, gg), axis=1)
    lc = lw.reshape(m, gg) - lmean[:, None]
    wlc = wf * lc
    lvar = np.sum(wlc * lc, axis=1)
    r = rw.reshape(m, ns, gg) - lmean[:, None, None]  # (M, S, g²) float64
    mom = r @ np.stack([wf, wlc], axis=2)  # (M, S, 2): Σ w r', Σ w lc r'
    rmean = mom[:, :, 0]
    rvar = np.maximum((np.square(r, out=r) @ wf[:, :, None])[:, :, 0] - rmean * rmean, 0.0)
    # Σ w lc (r' - mean r') = Σ w lc r' - mean r' Σ w lc (the last sum is zero up to rounding).
    cov = mom[:, :, 1] - rmean * np.sum(wlc, axis=1)[:, None]
    return cov / np.sqrt(np.maximum(lvar[:, None] * rvar, 1e-12))  # (M, S)


def _parabola_peak(
    ncc: NDArray[np.float64],
    disparity0: NDArray[np.float64],
    shifts: NDArray[np.floating[Any]],
    step: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Disparity at the parabola vertex through each row's best NCC and its neighbours (nan where the best
    shift is on the border), and the (M,) peak NCC."""
    m = ncc.shape[0]
    k = np.argmax(ncc, axis=1)
    rows = np.arange(m)
    peak = ncc[rows, k]
    interior = (k > 0) & (k < shifts.size - 1)
    kc = np.clip(k, 1, shifts.size - 2)
    c_m, c_0, c_p = ncc[rows, kc - 1], ncc[rows, kc], ncc[rows, kc + 1]
    denom = c_m - 2.0 * c_0 + c_p
    frac = np.where(denom < -1e-12, 0.5 * (c_m - c_p) / np.where(denom < -1e-12, denom, -1.0), 0.0)
    frac = np.clip(frac, -0.5, 0.5)
    disparity = disparity0 + shifts[kc] + frac * step
    return np.where(interior, disparity, np.nan), peak


#: NCC differences below this are taken as noise by the distinctness test of :func:`search_along_rows`.
_NCC_NOISE = 0.05


def search_along_rows(
    left: NDArray[np.uint8], right: NDArray[np.uint8], regions_l: EllipseRegions, cfg: StereoConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Each left region's disparity found in the right image along its row, without right regions.

    Coarse search for ``right_regions="search"``: both images reduced ``search_level`` times (``cv2.pyrDown``),
    each region's Gaussian-weighted window (:func:`ncc_refine`'s, on a ``search_grid`` grid) compared by NCC
    with the right image at every whole disparity of ``[min_disparity_px, max_disparity_px]`` at that level
    (positions whose window would leave the image are not candidates). A region is kept when its best shift
    is distinct: ``(1 - best NCC + e) / (1 - best NCC at least 1.5 coarse pixels away + e) < search_ratio``
    (a repeated texture along the row gives two near-equal peaks). ``e`` = :data:`_NCC_NOISE`: near 1, NCC
    differences of a few hundredths are the images' noise, and two peaks of 0.998 and 0.990 are as
    ambiguous as two of 0.95 and 0.94. The caller refines the kept disparities with
    :func:`ncc_refine` (±``ncc_search_px`` at full size) and its ``min_ncc``.

    Returns:
        ((N,) full-size disparity of the best shift, (N,) that ratio, (N,) kept).
    """
    n = len(regions_l)
    if n == 0:
        return np.zeros((0,)), np.zeros((0,)), np.zeros((0,), dtype=bool)
    f = 2**cfg.search_level
    small_l, small_r = left, right
    for _ in range(cfg.search_level):
        small_l, small_r = cv2.pyrDown(small_l), cv2.pyrDown(small_r)
    center = (regions_l.center_px + 0.5) / f - 0.5  # pyrDown's pixel centres
    g = cfg.search_grid
    xs, ys, w = _ncc_window_grid(center, regions_l.shape_px2 / (f * f), g, cfg.ncc_window_scale, 2.0)
    lw = _left_windows(small_l, xs, ys)
    shifts = np.arange(np.floor(cfg.min_disparity_px / f), np.ceil(cfg.max_disparity_px / f) + 1.0)
    # Chunks of regions keep the (regions x shifts x window) arrays to a few MB.
    chunk = max(1, 4096 // max(shifts.size, 1))
    scores = np.empty((n, shifts.size))
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        rw = _right_windows(small_r, xs[a:b], ys[a:b], np.zeros(b - a), shifts)
        scores[a:b] = _window_ncc(w[a:b], lw[a:b], rw)
    scores[xs.min(axis=(1, 2))[:, None] - shifts[None, :] < 0.0] = -1.0  # window left of the image
    k = np.argmax(scores, axis=1)
    best = scores[np.arange(n), k]
    away = np.abs(shifts[None, :] - shifts[k][:, None]) > 1.5
    second = np.max(np.where(away, scores, -1.0), axis=1, initial=-1.0)
    ratio = (1.0 - best + _NCC_NOISE) / (1.0 - second + _NCC_NOISE)
    kept = (best > -1.0) & (ratio < cfg.search_ratio)
    return shifts[k] * f, ratio, kept


def candidate_pairs(
    regions_l: EllipseRegions, regions_r: EllipseRegions, cfg: StereoConfig
) -> NDArray[np.bool_]:
    """Left/right region pairs that the geometry of a rectified rig allows (before any descriptor).

    A pair is a candidate when the centres lie on the same rows (``|Δv| <= row_tol_px``), the disparity lies
    in ``[min_disparity_px, max_disparity_px]`` (± ``ncc_search_px`` of slack for the refinement), both regions
    have the same polarity, vertical extents ``sqrt(Σ_yy)`` within ``max_height_ratio`` and areas within
    ``max_area_ratio``.

    Args:
        regions_l: left regions (N_l).
        regions_r: right regions (N_r).
        cfg: stereo parameters.

    Returns:
        (N_l, N_r) bool candidate mask.
    """
    cl, cr = regions_l.center_px, regions_r.center_px
    valid = np.abs(cl[:, None, 1] - cr[None, :, 1]) <= cfg.row_tol_px
    disp = cl[:, None, 0] - cr[None, :, 0]
    valid &= (disp >= cfg.min_disparity_px - cfg.ncc_search_px) & (
        disp <= cfg.max_disparity_px + cfg.ncc_search_px
    )
    valid &= regions_l.polarity[:, None] == regions_r.polarity[None, :]
    # Ratios as log differences: |log a - log b| <= log r is max/min <= r.
    lh_l, lh_r = 0.5 * np.log(regions_l.shape_px2[:, 1, 1]), 0.5 * np.log(regions_r.shape_px2[:, 1, 1])
    valid &= np.abs(lh_l[:, None] - lh_r[None, :]) <= np.log(cfg.max_height_ratio)
    la_l, la_r = np.log(regions_l.area_px), np.log(regions_r.area_px)
    valid &= np.abs(la_l[:, None] - la_r[None, :]) <= np.log(cfg.max_area_ratio)
    return np.asarray(valid, dtype=bool)


def match_regions(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    regions_l: EllipseRegions,
    regions_r: EllipseRegions,
    desc_l: NDArray[np.float32],
    desc_r: NDArray[np.float32],
    cfg: StereoConfig | None = None,
    candidates: NDArray[np.bool_] | None = None,
    *,
    refine_elsewhere: RefineElsewhere | None = None,
    timings_ms: dict[str, float] | None = None,
) -> StereoMatches:
    """Match left and right regions of a rectified pair (see the module docstring for the constraints).

    Args:
        left: (H, W) uint8 rectified left image.
        right: (H, W) uint8 rectified right image.
        regions_l: left regions (N_l).
        regions_r: right regions (N_r).
        desc_l: (N_l, D) float32 left descriptors.
        desc_r: (N_r, D) float32 right descriptors.
        cfg: stereo parameters.
        candidates: (N_l, N_r) bool mask of :func:`candidate_pairs`, computed here when None.
        refine_elsewhere: when given and there are at least 64 matches, the NCC refinement of half of them is
            handed to it (another thread or process) while the calling thread refines the other half (each
            match is refined on its own: the results are the same).
        timings_ms: when given, the wall time of the steps is added to it, ms: ``match_descriptors``
            (distances, ratio and mutual tests) and ``match_ncc`` (sub-pixel refinement).

    Returns:
        The accepted matches with sub-pixel disparities.
    """
    cfg = cfg or StereoConfig()
    nl, nr = len(regions_l), len(regions_r)
    if nl == 0 or nr == 0:
        e = np.zeros((0,), dtype=np.intp)
        z = np.zeros((0,))
        return StereoMatches(e, e.copy(), z, z.copy(), z.copy(), z.copy())
    t0 = time.perf_counter()
    valid = candidate_pairs(regions_l, regions_r, cfg) if candidates is None else candidates
    cl, cr = regions_l.center_px, regions_r.center_px
    dist = descriptor_distances(desc_l, desc_r)
    minor_r = ellipse_axes(regions_r.shape_px2)[0][:, 1]
    il, ir, d1, r = ratio_and_mutual(dist, valid, cr, minor_r, cfg.max_descriptor_dist, cfg.ratio, cfg.mutual)
    d0 = cl[il, 0] - cr[ir, 0]
    t1 = time.perf_counter()
    if cfg.refine == "ncc":
        disparity, ncc = refine_split(left, right, cl[il], regions_l.shape_px2[il], d0, cfg, refine_elsewhere)
        ok = np.isfinite(disparity) & (ncc >= cfg.min_ncc)
    else:
        disparity, ncc = d0, np.full(d0.shape, np.nan)
        ok = np.ones(d0.shape, dtype=bool)
    ok &= (disparity >= cfg.min_disparity_px) & (disparity <= cfg.max_disparity_px)
    if timings_ms is not None:
        t2 = time.perf_counter()
        timings_ms["match_descriptors"] = timings_ms.get("match_descriptors", 0.0) + 1e3 * (t1 - t0)
        timings_ms["match_ncc"] = timings_ms.get("match_ncc", 0.0) + 1e3 * (t2 - t1)
    return StereoMatches(il[ok], ir[ok], disparity[ok], d1[ok], r[ok], ncc[ok])


def refine_split(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    c_m: NDArray[np.float64],
    s_m: NDArray[np.float64],
    d0: NDArray[np.float64],
    cfg: StereoConfig,
    refine_elsewhere: RefineElsewhere | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`ncc_refine` of the matches (left centres ``c_m``, ellipses ``s_m``, centroid disparities ``d0``),
    the second half handed to ``refine_elsewhere`` (when given, for 64 matches or more) while this thread
    refines the first."""
    # Worth a hand-over only for many matches (≈ 60-80 µs each): a small job mostly waits for the
    # other thread to be scheduled when the cores are busy.
    if refine_elsewhere is not None and c_m.shape[0] >= 64:
        h = c_m.shape[0] // 2
        rest = refine_elsewhere(c_m[h:], s_m[h:], d0[h:])
        d_a, ncc_a = ncc_refine(left, right, c_m[:h], s_m[:h], d0[:h], cfg)
        d_b, ncc_b = rest()
        return np.concatenate([d_a, d_b]), np.concatenate([ncc_a, ncc_b])
    return ncc_refine(left, right, c_m, s_m, d0, cfg)


def pair_keypoints(left: NDArray[np.uint8], right: NDArray[np.uint8], cfg: StereoConfig) -> StereoKeypoints:
    """The stereo corner keypoints of a pair (:func:`~vision_submaps.frontend.keypoints.stereo_keypoints`) under
    the front end's settings (``cfg.keypoints``, the row tolerance and the disparity range): the one call of
    the front end and of its worker process."""
    return stereo_keypoints(
        left, right, cfg.keypoints, cfg.row_tol_px, cfg.min_disparity_px, cfg.max_disparity_px
    )
