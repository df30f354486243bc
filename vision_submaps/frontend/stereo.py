"""Stereo matching of region landmarks on rectified pairs, and their triangulation with covariance.

Front end of the map (paper Sec. IV): regions detected in both rectified images (:mod:`vision_submaps.frontend.regions`)
and described by RootSIFT (:mod:`vision_submaps.frontend.descriptors`) are matched under the epipolar constraint of a
rectified rig, refined to sub-pixel disparity and triangulated into the rectified left camera frame:

    X = (u - cx) b / d,   Y = (v - cy) (fx / fy) b / d,   Z = fx b / d                (stereo back-projection)

with ``(u, v)`` the left centre, ``d = u_left - u_right`` the disparity, ``fx, fy, cx, cy`` the rectified left
intrinsics and ``b`` the baseline. The 3x3 point covariance is ``J diag(σ_u², σ_v², σ_d²) J^T`` with ``J`` the
Jacobian of the back-projection with respect to ``(u, v, d)`` (:func:`backprojection_jacobian`).

Matching (:func:`match_regions`): a left/right pair is a candidate when the centres lie on the same rows
(``|Δv| <= row_tol_px``), the disparity lies in ``[min_disparity_px, max_disparity_px]``, both regions have the
same polarity, similar vertical extent (a rectified pair maps a surface patch by a horizontal shear and
stretch only, so the vertical extent is preserved) and similar area. Among candidates, descriptor distance
with Lowe's ratio test and a mutual-nearest check picks the match. Sub-pixel disparity is refined by
Gaussian-weighted NCC along the row with a parabola fit (``refine="ncc"``) or taken from the region centroids
(``refine="centroid"``); docs/frontend.md compares them on Middlebury.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from typing import TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.rig import StereoRig
from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import ConfigError, InputError, VisionSubmapsError
from vision_submaps.core.types import StereoLandmarks

from .descriptors import DESCRIPTOR_DIM, DescriptorConfig, RegionDescriptor
from .regions import EllipseRegions, RegionConfig, as_grey_u8, detect_regions, ellipse_axes
from .worker import ImageWorker

logger = logging.getLogger(__name__)

REFINE_METHODS = ("ncc", "centroid")
#: Starts the NCC refinement of some matches elsewhere, from their (M, 2) left centres, (M, 2, 2) ellipses and
#: (M,) centroid disparities; returns a function that waits for ((M,) disparities, (M,) peak NCC).
RefineElsewhere = Callable[
    [NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    Callable[[], tuple[NDArray[np.float64], NDArray[np.float64]]],
]

_R = TypeVar("_R")


@dataclass(frozen=True)
class StereoConfig:
    """Parameters of the stereo front end (detection and description configs nested)."""

    regions: RegionConfig = field(default_factory=RegionConfig)  # region detection
    descriptors: DescriptorConfig = field(default_factory=DescriptorConfig)  # region description
    row_tol_px: float = 2.0  # max |v_left - v_right| of a candidate pair, pixels (rectification residual)
    min_disparity_px: float = 1.0  # smallest disparity accepted, pixels (farthest point)
    max_disparity_px: float = 192.0  # largest disparity accepted, pixels (nearest point)
    max_height_ratio: float = 1.3  # max ratio of the vertical extents sqrt(Σ_yy) of a candidate pair
    max_area_ratio: float = 2.0  # max ratio of the ellipse areas of a candidate pair
    max_descriptor_dist: float = 0.75  # max L2 distance between RootSIFT descriptors (unit norm; 0..sqrt 2)
    ratio: float = (
        0.85  # Lowe ratio: best distance / second-best distance (among distinct regions) below this
    )
    mutual: bool = True  # keep a match only if it is also the right region's best left candidate
    refine: str = "ncc"  # sub-pixel disparity: "ncc" (row NCC + parabola) or "centroid" (region centroids)
    ncc_window_scale: float = 1.0  # NCC Gaussian window σ in units of the ellipse axes
    ncc_search_px: float = 3.0  # NCC searches ±this around the centroid disparity, pixels
    ncc_grid: int = 15  # NCC window sampled on ncc_grid x ncc_grid cells (≥ 1 px apart) around the centre
    ncc_max_cell_px: float = 1.0  # largest spacing of the NCC grid cells, pixels (1 = plain pixel grid)
    min_ncc: float = 0.9  # matches whose best NCC is lower are rejected
    sigma_u_px: float = 0.2  # std. dev. of the left centre's u, pixels (region centroid noise)
    sigma_v_px: float = 0.2  # std. dev. of the left centre's v, pixels
    sigma_d_px: float = 0.2  # std. dev. of the disparity, pixels
    # Sparse scenes: once a pair's left image keeps fewer than sparse_below regions (0: never), the next pairs
    # are detected with sparse_regions (finer MSER steps, looser stability), until the left image keeps at least
    # sparse_exit x sparse_below regions again (StereoFrontend.sparse_scene).
    sparse_below: int = 100
    sparse_exit: float = 1.6
    sparse_regions: RegionConfig = field(
        default_factory=lambda: RegionConfig(mser_delta=3, mser_max_variation=0.5)
    )  # region detection in sparse scenes
    parallel_detect: bool = True  # detect and describe the left and right images at the same time
    right_in_process: bool = True  # with parallel_detect: the right image in a child process, not a thread

    def __post_init__(self) -> None:
        if self.refine not in REFINE_METHODS:
            raise ConfigError(f"StereoConfig.refine must be one of {REFINE_METHODS}, got {self.refine!r}")
        if not (0.0 < self.min_disparity_px < self.max_disparity_px):
            raise ConfigError("StereoConfig: need 0 < min_disparity_px < max_disparity_px")
        if min(self.sigma_u_px, self.sigma_v_px, self.sigma_d_px) <= 0.0:
            raise ConfigError("StereoConfig: pixel noise std. devs. must be > 0")
        if not (0.0 < self.ratio <= 1.0) or self.row_tol_px < 0.0:
            raise ConfigError("StereoConfig: need 0 < ratio <= 1 and row_tol_px >= 0")
        if self.sparse_below < 0 or self.sparse_exit < 1.0:
            raise ConfigError("StereoConfig: need sparse_below >= 0 and sparse_exit >= 1")


# ---------------------------------------------------------------------------------------------------------------
# Triangulation (float64)
# ---------------------------------------------------------------------------------------------------------------


def triangulate(
    center_px: NDArray[np.float64], disparity_px: NDArray[np.float64], cam: StereoCamera
) -> NDArray[np.float64]:
    """Stereo back-projection of left pixels with disparities into the rectified left camera frame.

    Args:
        center_px: (N, 2) left image points (u, v), pixels.
        disparity_px: (N,) disparities u_left - u_right (> 0), pixels.
        cam: rectified intrinsics and baseline.

    Returns:
        (N, 3) float64 points (X, Y, Z), metres, left camera frame (x right, y down, z forward).
    """
    uv = np.asarray(center_px, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(disparity_px, dtype=np.float64).reshape(-1)
    bd = cam.baseline_m / d
    return np.stack(
        [(uv[:, 0] - cam.cx_px) * bd, (uv[:, 1] - cam.cy_px) * (cam.fx_px / cam.fy_px) * bd, cam.fx_px * bd],
        axis=1,
    )


def backprojection_jacobian(
    center_px: NDArray[np.float64], disparity_px: NDArray[np.float64], cam: StereoCamera
) -> NDArray[np.float64]:
    """Jacobian of :func:`triangulate` with respect to (u, v, d).

    Returns:
        (N, 3, 3) float64, rows (X, Y, Z), columns (u, v, d), metres per pixel.
    """
    uv = np.asarray(center_px, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(disparity_px, dtype=np.float64).reshape(-1)
    b, r = cam.baseline_m, cam.fx_px / cam.fy_px
    jac = np.zeros((d.shape[0], 3, 3))
    jac[:, 0, 0] = b / d
    jac[:, 0, 2] = -(uv[:, 0] - cam.cx_px) * b / d**2
    jac[:, 1, 1] = r * b / d
    jac[:, 1, 2] = -(uv[:, 1] - cam.cy_px) * r * b / d**2
    jac[:, 2, 2] = -cam.fx_px * b / d**2
    return jac


def triangulation_covariance(
    center_px: NDArray[np.float64],
    disparity_px: NDArray[np.float64],
    cam: StereoCamera,
    sigma_u_px: float,
    sigma_v_px: float,
    sigma_d_px: float,
) -> NDArray[np.float64]:
    """First-order covariance ``J diag(σ_u², σ_v², σ_d²) J^T`` of triangulated points; (N, 3, 3), m²."""
    jac = backprojection_jacobian(center_px, disparity_px, cam)
    pix = np.diag([sigma_u_px**2, sigma_v_px**2, sigma_d_px**2])
    cov = jac @ pix @ np.transpose(jac, (0, 2, 1))
    return 0.5 * (cov + np.transpose(cov, (0, 2, 1)))


# ---------------------------------------------------------------------------------------------------------------
# Matching
# ---------------------------------------------------------------------------------------------------------------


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


def _descriptor_distances(desc_a: NDArray[np.float32], desc_b: NDArray[np.float32]) -> NDArray[np.float64]:
    """(Na, Nb) L2 distances of unit-norm descriptors (float32 products, enough for ranking), as float64."""
    a, b = np.asarray(desc_a, np.float32), np.asarray(desc_b, np.float32)
    d2 = np.sum(a * a, 1)[:, None] + np.sum(b * b, 1)[None, :] - 2.0 * (a @ b.T)
    return np.sqrt(np.maximum(d2, 0.0)).astype(np.float64)


def _ratio_and_mutual(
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


def _ncc_refine(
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
    half = (g - 1) / 2.0
    step = 0.5
    n_shift = int(round(cfg.ncc_search_px / step))
    shifts = np.arange(-n_shift, n_shift + 1) * step  # (S,)
    sw = (cfg.ncc_window_scale**2) * shape_l  # Gaussian window covariance Σ_w = s² Σ, pixels²
    # The grid spans ±2.5 σ of the window along x and y; cells are 1 px apart for small regions and
    # stretched for large ones (bilinear sampling), so that the region's boundary always lies inside.
    sx = np.clip(2.5 * np.sqrt(sw[:, 0, 0]) / half, 1.0, cfg.ncc_max_cell_px)
    sy = np.clip(2.5 * np.sqrt(sw[:, 1, 1]) / half, 1.0, cfg.ncc_max_cell_px)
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
    lmap_x, lmap_y = xs.reshape(m * g, g).astype(np.float32), ys.reshape(m * g, g).astype(np.float32)
    lw = cv2.remap(left, lmap_x, lmap_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lw = lw.astype(np.float64).reshape(m, g, g)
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
    ncc = cov / np.sqrt(np.maximum(lvar[:, None] * rvar, 1e-12))  # (M, S)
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
    dist = _descriptor_distances(desc_l, desc_r)
    minor_r = ellipse_axes(regions_r.shape_px2)[0][:, 1]
    il, ir, d1, r = _ratio_and_mutual(
        dist, valid, cr, minor_r, cfg.max_descriptor_dist, cfg.ratio, cfg.mutual
    )
    d0 = cl[il, 0] - cr[ir, 0]
    t1 = time.perf_counter()
    if cfg.refine == "ncc":
        c_m, s_m = cl[il], regions_l.shape_px2[il]
        # Worth a hand-over only for many matches (≈ 60-80 µs each): a small job mostly waits for the
        # other thread to be scheduled when the cores are busy.
        if refine_elsewhere is not None and il.size >= 64:
            h = il.size // 2
            rest = refine_elsewhere(c_m[h:], s_m[h:], d0[h:])
            d_a, ncc_a = _ncc_refine(left, right, c_m[:h], s_m[:h], d0[:h], cfg)
            d_b, ncc_b = rest()
            disparity, ncc = np.concatenate([d_a, d_b]), np.concatenate([ncc_a, ncc_b])
        else:
            disparity, ncc = _ncc_refine(left, right, c_m, s_m, d0, cfg)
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


# ---------------------------------------------------------------------------------------------------------------
# Rectification check
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RectificationCheck:
    """Outcome of :func:`check_rectified`.

    Attributes:
        n_matches: descriptor matches found without the row constraint.
        median_abs_dy_px: median |v_left - v_right| of those matches, pixels (nan without matches).
        fraction_on_rows: fraction of the matches with |Δv| <= the tolerance.
        rectified: False when there are enough matches and they are clearly off the rows.
        message: one sentence saying what was found.
    """

    n_matches: int
    median_abs_dy_px: float
    fraction_on_rows: float
    rectified: bool
    message: str


def check_rectified(
    left: NDArray[np.generic],
    right: NDArray[np.generic],
    cfg: StereoConfig | None = None,
    max_median_dy_px: float = 1.5,
    min_matches: int = 15,
    warn: bool = True,
) -> RectificationCheck:
    """Test whether a stereo pair looks rectified: match regions by descriptor alone and look at |Δv|.

    Args:
        left: (H, W) left image.
        right: (H, W) right image of the same size.
        cfg: front-end parameters (detection, description, row tolerance).
        max_median_dy_px: the pair is reported unrectified if the median |Δv| exceeds this, pixels.
        min_matches: with fewer matches the check is inconclusive and reports ``rectified=True``.
        warn: log a warning when the pair is not rectified (callers that raise instead pass False).

    Returns:
        The check; a warning is logged when the pair is not rectified (and ``warn``).
    """
    cfg = cfg or StereoConfig()
    gl, gr = _check_pair(left, right)
    rl, rr = detect_regions(gl, cfg.regions), detect_regions(gr, cfg.regions)
    describer = RegionDescriptor(cfg.descriptors)
    dl = describer.describe(gl, rl.center_px, rl.shape_px2)
    dr = describer.describe(gr, rr.center_px, rr.shape_px2)
    valid = rl.polarity[:, None] == rr.polarity[None, :]
    dist = _descriptor_distances(dl, dr)
    minor_r = ellipse_axes(rr.shape_px2)[0][:, 1] if len(rr) else np.zeros((0,))
    il, ir, _, _ = _ratio_and_mutual(dist, valid, rr.center_px, minor_r, 0.6, 0.8, True)
    n = int(il.size)
    if n == 0:
        return RectificationCheck(
            0, float("nan"), float("nan"), True, "no descriptor matches: check inconclusive"
        )
    ady = np.abs(rl.center_px[il, 1] - rr.center_px[ir, 1])
    med = float(np.median(ady))
    frac = float(np.mean(ady <= cfg.row_tol_px))
    if n < min_matches:
        msg = f"only {n} descriptor matches (median |dy| {med:.2f} px): check inconclusive"
        return RectificationCheck(n, med, frac, True, msg)
    ok = med <= max_median_dy_px
    msg = (
        f"{n} descriptor matches, median |dy| = {med:.2f} px, {100 * frac:.0f}% within {cfg.row_tol_px:g} px of "
        f"their row: "
        + ("the pair looks rectified" if ok else "the pair is NOT rectified (rectify it with the rig)")
    )
    if not ok and warn:
        logger.warning(msg)
    return RectificationCheck(n, med, frac, ok, msg)


# ---------------------------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------------------------


def _check_pair(
    left: NDArray[np.generic], right: NDArray[np.generic]
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    gl, gr = as_grey_u8(left, "left image"), as_grey_u8(right, "right image")
    if gl.shape != gr.shape:
        raise InputError(
            "stereo pair",
            f"left image is {gl.shape[1]}x{gl.shape[0]} but right image is {gr.shape[1]}x{gr.shape[0]} "
            "(a rectified pair has equal sizes)",
        )
    return gl, gr


@dataclass(frozen=True)
class FrontendResult:
    """Everything the front end computed for one pair (for overlays, debugging and benchmarks).

    Attributes:
        landmarks: the matched, triangulated landmarks.
        regions_left: all left regions.
        regions_right: all right regions.
        matches: the accepted matches (indices into the region sets; same order as ``landmarks``).
        timings_ms: per step, milliseconds. CPU time of the thread that ran the step: detect_left,
            detect_right, describe (sum over both images). Wall time: detect_wall, describe_wall (the two
            images run in parallel with ``parallel_detect``), detect_describe_wall, match, triangulate, total.
            cpu_total: CPU time of the whole process during the call (all threads, including unrelated ones),
            plus that of the right image's steps in the worker process (``right_in_process``).
            described_left, described_right: numbers of regions described (those with a stereo candidate).
            sparse_scene: 1 when the pair used the sparse-scene settings. right_prefetched: 1 when the right
            image was detected ahead of the call (:meth:`StereoFrontend.prefetch`; detect_wall then covers only
            the rest of its detection).
            Steps, CPU time of the thread that ran them: left_mser, left_moments, left_filters, left_suppress
            (detection, :func:`~vision_submaps.frontend.regions.detect_regions`), left_patches, left_sift
            (description), and the same for right_*; wall time: match_descriptors, match_ncc.
    """

    landmarks: StereoLandmarks
    regions_left: EllipseRegions
    regions_right: EllipseRegions
    matches: StereoMatches
    timings_ms: dict[str, float]


class StereoFrontend:
    """The region-landmark front end for a sequence: holds the descriptor modules between frames.

    Sparse scenes. The map and the covisibility graph need landmarks in every view: a room with plain walls seen
    from its middle gives a few dozen regions at the default stability settings, too few for the new area's
    landmarks to form their own cluster (an area entered that way is never split off) and for the pose to stay
    well constrained. When a pair's left image keeps fewer than ``cfg.sparse_below`` regions, the following
    pairs are detected with ``cfg.sparse_regions`` (MSER delta 3, max variation 0.5: about 1.4-2x the regions,
    at equal stereo accuracy, docs/frontend.md); once the left image keeps ``cfg.sparse_exit`` times that many
    again, the default returns. Both images of a pair always use the same settings; the decision uses the
    previous pair, so no image is detected twice, and the hysteresis keeps the settings from flipping on every
    frame. :attr:`sparse_scene` holds the current mode (a caller that rebuilds the front end restores it).

    Args:
        camera: rectified rig (``StereoRig``/``StereoCamera``), or None for disparities only (points are nan).
        cfg: front-end parameters.
    """

    def __init__(self, camera: StereoRig | StereoCamera | None, cfg: StereoConfig | None = None) -> None:
        self.cfg = cfg or StereoConfig()
        self.camera = StereoCamera.from_rig(camera) if camera is not None else None
        self.describer = RegionDescriptor(self.cfg.descriptors)
        in_process = self.cfg.parallel_detect and self.cfg.right_in_process
        self._worker: ImageWorker | None = None
        if in_process:
            try:
                self._worker = ImageWorker(self.cfg)
            except VisionSubmapsError as exc:
                logger.warning("%s; the right image is processed in a thread instead", exc)
        # The thread also serves the pairs that arrive while the worker process is still starting.
        self._pool = ThreadPoolExecutor(max_workers=1) if self.cfg.parallel_detect else None
        self.sparse_scene = False  # the next pair is detected with cfg.sparse_regions
        # A right image sent to the worker ahead of its pair (prefetch), and its settings.
        self._prefetched: tuple[NDArray[np.uint8], RegionConfig] | None = None

    def _update_sparse_scene(self, n_left: int) -> None:
        """Switch the detection settings of the next pair from the left region count of this one."""
        cfg = self.cfg
        if not cfg.sparse_below:
            return
        sparse = (
            n_left < cfg.sparse_exit * cfg.sparse_below if self.sparse_scene else n_left < cfg.sparse_below
        )
        if sparse != self.sparse_scene:
            logger.info(
                "front end: %d regions in the left image; %s", n_left,
                "sparse scene, finer detection from the next pair" if sparse else "default detection again",
            )  # fmt: skip
        self.sparse_scene = sparse

    def wait_for_worker(self, timeout_s: float = 60.0) -> bool:
        """Block until the worker process (``right_in_process``) has started; False without one or on timeout.

        Pairs processed before that use the second thread instead (same results); benchmarks wait so that every
        timed pair uses the worker.
        """
        return self._worker is not None and self._worker.wait_ready(timeout_s)

    def prefetch(self, right: NDArray[np.generic]) -> bool:
        """Start detecting the next pair's right image in the worker process now, ahead of :meth:`process`.

        The right image's detection is the longest step of a pair (it sets the pair's wall time, the left image
        being detected meanwhile). A caller that has the next pair before it has finished with the current one
        (the runner reads it ahead while the later stages run on one core) sends the right image here, and the
        worker detects it on the otherwise idle core; :meth:`process` of that pair then takes the regions
        instead of detecting the image again. The settings are the ones that pair gets (:attr:`sparse_scene`
        as the last pair left it), so the landmarks are identical with and without a prefetch; a prefetched
        image that is not the pair's right image is discarded. Not to be called while :meth:`process` runs.

        Args:
            right: the next pair's rectified right image.

        Returns:
            True if the image was sent; False without a ready worker process, or with one prefetch pending.
        """
        worker = self._worker if self._worker is not None and self._worker.ready else None
        if worker is None or self._prefetched is not None:
            return False
        grey = as_grey_u8(right, "right image")
        if np.shares_memory(grey, right):
            grey = grey.copy()  # the caller may reuse its buffer for the next image before process
        rcfg = self.cfg.sparse_regions if self.sparse_scene else self.cfg.regions
        worker.detect(grey, rcfg)
        self._prefetched = (grey, rcfg)
        return True

    def _take_prefetched(self, grey: NDArray[np.uint8], rcfg: RegionConfig) -> bool:
        """Whether the pending prefetch (if any) was made of ``grey`` with ``rcfg``, so that the worker's next
        result is this pair's right regions. A prefetch of another image is forgotten: the worker drops its
        reply at the next request."""
        pre, self._prefetched = self._prefetched, None
        return pre is not None and pre[1] == rcfg and np.array_equal(pre[0], grey)

    def close(self) -> None:
        """Stop the detection thread and worker process (the front end can no longer be used)."""
        self._prefetched = None  # its reply, if not read yet, is dropped by the worker's close
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def __enter__(self) -> StereoFrontend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def process(self, left: NDArray[np.generic], right: NDArray[np.generic]) -> FrontendResult:
        """Detect, describe, match and triangulate one rectified pair.

        Args:
            left: (H, W) grey or (H, W, 3) BGR rectified left image.
            right: the rectified right image, same size.

        Returns:
            The landmarks with the intermediate results and per-step timings.

        Raises:
            InputError: the images are not images or differ in size.
        """
        cfg = self.cfg
        gl, gr = _check_pair(left, right)
        t0 = time.perf_counter()
        c0 = time.process_time()
        # 1. Regions of both images; the right image on the other core (OpenCV releases the GIL).
        steps: dict[str, float] = {}
        worker = self._worker if self._worker is not None and self._worker.ready else None
        sparse = self.sparse_scene
        rcfg = cfg.sparse_regions if sparse else cfg.regions
        prefetched = self._take_prefetched(gr, rcfg)  # only ever sent to a ready worker
        wait_right = worker.result if worker is not None and prefetched else self._start_right(
            partial(worker.detect, gr, rcfg) if worker else None, partial(self._detect, gr, rcfg)
        )  # fmt: skip
        rl, tdl, sl = self._detect(gl, rcfg)
        rr, tdr, sr = wait_right()
        self._update_sparse_scene(len(rl))
        t1 = time.perf_counter()
        # 2. Only regions that take part in a geometric candidate pair need a descriptor.
        valid = candidate_pairs(rl, rr, cfg) if len(rl) and len(rr) else np.zeros((len(rl), len(rr)), bool)
        use_l, use_r = np.nonzero(valid.any(axis=1))[0], np.nonzero(valid.any(axis=0))[0]
        wait_described = self._start_right(
            partial(worker.describe, use_r, gl) if worker else None, partial(self._describe, (gr, rr, use_r))
        )  # fmt: skip
        dl_sub, tsl, pl = self._describe((gl, rl, use_l))
        dr_sub, tsr, pr = wait_described()
        for side, d in (("left", sl), ("right", sr), ("left", pl), ("right", pr)):
            steps.update({f"{side}_{k}": v for k, v in d.items()})
        t2 = time.perf_counter()
        # 3. Matching among the described regions (the ratio and mutual tests only ever look at candidates).
        sub = match_regions(
            gl, gr, rl.subset(use_l), rr.subset(use_r), dl_sub, dr_sub, cfg, valid[np.ix_(use_l, use_r)],
            refine_elsewhere=lambda c, s, d0: self._start_right(
                partial(worker.refine, c, s, d0) if worker else None, partial(_ncc_refine, gl, gr, c, s, d0, cfg)
            ), timings_ms=steps,
        )  # fmt: skip
        matches = replace(sub, left_index=use_l[sub.left_index], right_index=use_r[sub.right_index])
        t3 = time.perf_counter()
        desc_l = np.zeros((len(rl), DESCRIPTOR_DIM), dtype=np.float32)
        desc_l[use_l] = dl_sub
        landmarks = self.landmarks_from_matches(rl, rr, desc_l, matches)
        t4 = time.perf_counter()
        t = {
            "detect_left": tdl,
            "detect_right": tdr,
            "describe": tsl + tsr,
            "detect_describe_wall": 1e3 * (t2 - t0),
            "detect_wall": 1e3 * (t1 - t0),
            "describe_wall": 1e3 * (t2 - t1),
            "match": 1e3 * (t3 - t2),
            "triangulate": 1e3 * (t4 - t3),
            "total": 1e3 * (t4 - t0),
            # This process's CPU time, plus the worker process's share (the CPU times it reported).
            "cpu_total": 1e3 * (time.process_time() - c0) + (tdr + tsr if worker is not None else 0.0),
            "described_left": float(use_l.size),
            "described_right": float(use_r.size),
            "sparse_scene": float(sparse),
            "right_prefetched": float(prefetched),
            **steps,
        }
        logger.debug(
            "front end: %d/%d regions (%d/%d described), %d landmarks, %.1f ms",
            len(rl), len(rr), use_l.size, use_r.size, len(landmarks), t["total"],
        )  # fmt: skip
        return FrontendResult(landmarks, rl, rr, matches, t)

    def _start_right(
        self, in_worker: Callable[[], Callable[[], _R]] | None, here: Callable[[], _R]
    ) -> Callable[[], _R]:
        """Start a step of the right image where the front end runs it; returns a function that waits for its
        result.

        ``in_worker`` sends the step to the worker process (None when the worker is off or not started yet),
        ``here`` computes it in this process: on the second thread when ``parallel_detect`` is on, else when
        the result is asked for (serial).
        """
        if in_worker is not None:
            return in_worker()
        if self._pool is not None:
            return self._pool.submit(here).result
        return here

    def _detect(
        self, grey: NDArray[np.uint8], rcfg: RegionConfig
    ) -> tuple[EllipseRegions, float, dict[str, float]]:
        """Regions of one image, the CPU time of the calling thread (ms) and that of each step (ms)."""
        steps: dict[str, float] = {}
        t0 = time.thread_time()
        regions = detect_regions(grey, rcfg, timings_ms=steps)
        return regions, 1e3 * (time.thread_time() - t0), steps

    def _describe(
        self, job: tuple[NDArray[np.uint8], EllipseRegions, NDArray[np.intp]]
    ) -> tuple[NDArray[np.float32], float, dict[str, float]]:
        """Descriptors of the regions ``index`` of one image, the CPU time of the calling thread (ms) and that
        of each step (ms)."""
        grey, regions, index = job
        steps: dict[str, float] = {}
        t0 = time.thread_time()
        desc = self.describer.describe(
            grey, regions.center_px[index], regions.shape_px2[index], timings_ms=steps
        )
        return desc, 1e3 * (time.thread_time() - t0), steps

    def landmarks_from_matches(
        self, rl: EllipseRegions, rr: EllipseRegions, desc_l: NDArray[np.float32], matches: StereoMatches
    ) -> StereoLandmarks:
        """Assemble :class:`StereoLandmarks` (triangulated when a camera is set) from matches."""
        cfg = self.cfg
        if len(matches) == 0:
            return StereoLandmarks.empty(desc_l.shape[1] if desc_l.ndim == 2 else 128)
        il, ir = matches.left_index, matches.right_index
        center = rl.center_px[il]
        shape = rl.shape_px2[il]
        axes, angle = ellipse_axes(shape)
        disparity = matches.disparity_px
        right_center = np.stack([center[:, 0] - disparity, rr.center_px[ir, 1]], axis=1)
        if self.camera is not None:
            points = triangulate(center, disparity, self.camera)
            cov = triangulation_covariance(
                center, disparity, self.camera, cfg.sigma_u_px, cfg.sigma_v_px, cfg.sigma_d_px
            )
        else:
            points = np.full((len(matches), 3), np.nan)
            cov = np.full((len(matches), 3, 3), np.nan)
        ncc = np.nan_to_num(matches.ncc, nan=1.0)
        quality = np.clip(0.5 * np.clip(ncc, 0.0, 1.0) + 0.5 * (1.0 - matches.ratio), 0.0, 1.0)
        return StereoLandmarks(
            center_px=center,
            shape_px2=shape,
            major_px=axes[:, 0],
            minor_px=axes[:, 1],
            angle_deg=angle,
            disparity_px=disparity,
            right_center_px=right_center,
            point_cam_m=points,
            point_cov_m2=cov,
            descriptor=np.ascontiguousarray(desc_l[il], dtype=np.float32),
            quality=quality,
        )


def match_and_triangulate(
    left: NDArray[np.generic],
    right: NDArray[np.generic],
    rig: StereoRig | StereoCamera | None,
    cfg: StereoConfig | None = None,
) -> StereoLandmarks:
    """The front end for one rectified pair: regions, descriptors, stereo matches, 3-D points with covariance.

    For a sequence, build one :class:`StereoFrontend` and call its ``process`` per frame instead (it keeps
    the descriptor modules and the detection threads).

    Args:
        left: (H, W) grey or (H, W, 3) BGR rectified left image.
        right: the rectified right image, same size.
        rig: the rectified rig (``vision_submaps.camera.rig.StereoRig`` with ``is_rectified`` or rectified images,
            or a :class:`StereoCamera`); None gives disparities only, with nan points.
        cfg: front-end parameters.

    Returns:
        The landmarks of the pair (empty for flat images).

    Raises:
        InputError: the images are not images or differ in size.
        CalibrationError: the rig has non-finite or impossible values.
    """
    # One pair: the second image in a thread (a worker process's start-up would cost more than it saves).
    with StereoFrontend(rig, replace(cfg or StereoConfig(), right_in_process=False)) as frontend:
        return frontend.process(left, right).landmarks
