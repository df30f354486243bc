"""Distinguished-region detection on rectified grey images: the landmark detector of the front end.

The paper (Sec. IV, ref. [18]) takes its visual landmarks from "distinguished regions extracted by a
perception-based grouping mechanism". This module implements that idea with two detectors:

* ``"mser"`` (default): maximally stable extremal regions (Matas et al. 2002, ``cv2.MSER_create``). An extremal
  region is a connected set of pixels all brighter (or darker) than its boundary, i.e. a grouping of pixels by
  the perceptual cue of closure/contrast; "maximally stable" keeps the groupings that persist over a range of
  thresholds.
* ``"graph"``: a graph-based over-segmentation whose adjacent regions are merged when their internal
  variation exceeds the contrast between them (Felzenszwalb & Huttenlocher 2004,
  ``cv2.ximgproc.segmentation.createGraphSegmentation``). Slower; kept as a measured alternative
  (see docs/frontend.md).

Every region becomes an ellipse with the same first and second moments as its pixel set, then the regions are
kept by size, compactness (fill ratio) and contrast against a ring just outside them, and nested near-duplicates
(MSER returns chains of nested regions) are suppressed greedily by ellipse overlap, keeping one per nest.

Ellipse convention (shared with :class:`vision_submaps.core.types.StereoLandmarks`): the shape matrix is
``Σ = 4 C`` with ``C`` the pixel covariance of the region, so that for a filled ellipse with semi-axes
``a >= b`` the eigenvalues of ``Σ`` are ``a²`` and ``b²``; the ellipse is ``{x : (x-c)^T Σ^-1 (x-c) <= 1}``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError, InputError

logger = logging.getLogger(__name__)

DETECTORS = ("mser", "graph")
NMS_KEEP = ("contrast", "largest", "smallest", "persistence")
#: Overlapping ellipse pairs of :func:`overlapping_pairs`: (P,) first indices, (P,) second indices, (P,) IoU.
OverlapPairs = tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]


@dataclass(frozen=True)
class RegionConfig:
    """Parameters of region detection and filtering (one stage config; the defaults were chosen by measurement,
    docs/frontend.md)."""

    detector: str = "mser"  # "mser" (extremal regions) or "graph" (merged over-segmentation)
    mser_delta: int = 5  # MSER stability step, grey levels
    mser_max_variation: float = 0.25  # MSER: max relative area change over ±delta grey levels
    mser_min_diversity: float = 0.2  # MSER: min relative area difference between a region and its parent
    mser_upsample: float = 1.0  # MSER on the image resized by this factor (bilinear), in [1, 4]; cost ~ s²
    graph_sigma: float = 0.8  # graph segmentation: Gaussian pre-smoothing, pixels
    graph_k: float = (
        300.0  # graph segmentation: merge threshold scale (larger k = larger segments), grey levels
    )
    min_area_px: int = 30  # smallest region kept, pixels
    max_area_frac: float = 0.02  # largest region kept, fraction of the image area
    min_minor_px: float = 1.5  # smallest semi-minor axis kept, pixels (rejects thin slivers)
    min_axis_ratio: float = 0.1  # smallest minor/major axis ratio kept (compactness)
    min_fill: float = 0.55  # smallest region area / ellipse area kept (compactness; 1 for a filled ellipse)
    min_contrast: float = 10.0  # smallest |mean inside - mean of the surrounding ring| kept, grey levels
    ring_scale: float = 1.4  # radius of the contrast ring, in units of the ellipse
    border_px: float = 2.0  # the ellipse's bounding box must stay this far inside the image, pixels
    nms_iou: float = 0.8  # suppress a region overlapping a better one by more than this intersection/union
    nms_keep: str = "contrast"  # which region of a nest survives: "contrast" (highest), "largest", "smallest", "persistence"
    nest_iou: float = (
        0.8  # nms_keep "persistence": IoU above which two regions of one polarity are the same nest level
    )
    max_regions: int = 1500  # keep at most this many regions per image (highest contrast first)

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise ConfigError(f"RegionConfig.detector must be one of {DETECTORS}, got {self.detector!r}")
        if self.min_area_px < 1 or not (0.0 < self.max_area_frac <= 1.0):
            raise ConfigError("RegionConfig: need min_area_px >= 1 and 0 < max_area_frac <= 1")
        if not (0.0 < self.nms_iou <= 1.0):
            raise ConfigError(f"RegionConfig.nms_iou must be in (0, 1], got {self.nms_iou}")
        if self.nms_keep not in NMS_KEEP:
            raise ConfigError(
                f"RegionConfig.nms_keep must be one of {', '.join(NMS_KEEP)}, got {self.nms_keep!r}"
            )
        if not (0.0 < self.nest_iou < 1.0):
            raise ConfigError(f"RegionConfig.nest_iou must be in (0, 1), got {self.nest_iou}")
        if self.mser_delta < 1:
            raise ConfigError(f"RegionConfig.mser_delta must be >= 1, got {self.mser_delta}")
        if not (1.0 <= self.mser_upsample <= 4.0):
            raise ConfigError(f"RegionConfig.mser_upsample must be in [1, 4], got {self.mser_upsample}")


@dataclass(frozen=True)
class EllipseRegions:
    """Regions detected in one image, as moment ellipses. N regions; every array's first axis is N.

    Attributes:
        center_px: (N, 2) float64, region centroid (x, y), pixels (pixel centres at integers).
        shape_px2: (N, 2, 2) float64, ellipse matrix Σ = 4·(pixel covariance), pixels².
        area_px: (N,) float64, number of pixels in the region.
        contrast: (N,) float64, mean grey inside minus mean grey on the surrounding ring (signed; > 0 bright).
        image_size: (width, height) of the image the regions were found in.
    """

    center_px: NDArray[np.float64]
    shape_px2: NDArray[np.float64]
    area_px: NDArray[np.float64]
    contrast: NDArray[np.float64]
    image_size: tuple[int, int] = field(default=(0, 0))

    def __len__(self) -> int:
        return int(self.center_px.shape[0])

    @property
    def axes_px(self) -> NDArray[np.float64]:
        """(N, 2) float64 semi-axes (major, minor), pixels."""
        return ellipse_axes(self.shape_px2)[0]

    @property
    def angle_deg(self) -> NDArray[np.float64]:
        """(N,) float64 angle of the major axis from the image x axis, degrees in (-90, 90]."""
        return ellipse_axes(self.shape_px2)[1]

    @property
    def polarity(self) -> NDArray[np.int8]:
        """(N,) int8, +1 for a region brighter than its surround, -1 for a darker one."""
        return np.where(self.contrast >= 0.0, 1, -1).astype(np.int8)

    def subset(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> EllipseRegions:
        """The regions selected by an integer index or boolean mask."""
        return EllipseRegions(
            center_px=self.center_px[index],
            shape_px2=self.shape_px2[index],
            area_px=self.area_px[index],
            contrast=self.contrast[index],
            image_size=self.image_size,
        )

    @staticmethod
    def empty(image_size: tuple[int, int] = (0, 0)) -> EllipseRegions:
        """No regions (a flat image)."""
        return EllipseRegions(
            center_px=np.zeros((0, 2)),
            shape_px2=np.zeros((0, 2, 2)),
            area_px=np.zeros((0,)),
            contrast=np.zeros((0,)),
            image_size=image_size,
        )


# ---------------------------------------------------------------------------------------------------------------
# Ellipse geometry (float64)
# ---------------------------------------------------------------------------------------------------------------


def ellipse_axes(shape_px2: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Semi-axes and major-axis angle of ellipse matrices.

    Args:
        shape_px2: (N, 2, 2) symmetric positive definite ellipse matrices Σ, pixels².

    Returns:
        ``(axes_px, angle_deg)``: (N, 2) semi-axes (major, minor) = sqrt of the eigenvalues of Σ, pixels, and
        (N,) angle of the major axis from the x axis, degrees in (-90, 90].
    """
    s = np.asarray(shape_px2, dtype=np.float64)
    a, b, c = s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]
    mean = 0.5 * (a + c)
    rad = np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b**2, 0.0))
    lam1 = mean + rad
    lam2 = np.maximum(mean - rad, 0.0)
    axes = np.stack([np.sqrt(lam1), np.sqrt(lam2)], axis=1)
    angle = np.degrees(0.5 * np.arctan2(2.0 * b, a - c))
    angle = np.where(angle <= -90.0, angle + 180.0, angle)
    return axes, angle


def ellipse_from_axes(
    major_px: NDArray[np.float64], minor_px: NDArray[np.float64], angle_deg: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Ellipse matrices Σ = R diag(major², minor²) R^T from semi-axes and angle; (N,) each → (N, 2, 2)."""
    th = np.radians(np.asarray(angle_deg, dtype=np.float64))
    c, s = np.cos(th), np.sin(th)
    a2, b2 = np.asarray(major_px, dtype=np.float64) ** 2, np.asarray(minor_px, dtype=np.float64) ** 2
    out = np.empty((th.shape[0], 2, 2))
    out[:, 0, 0] = c * c * a2 + s * s * b2
    out[:, 1, 1] = s * s * a2 + c * c * b2
    out[:, 0, 1] = out[:, 1, 0] = c * s * (a2 - b2)
    return out


def unit_disk_samples(n: int) -> NDArray[np.float64]:
    """(n, 2) deterministic, nearly uniform points in the unit disk (Vogel's sunflower spiral)."""
    k = np.arange(n, dtype=np.float64) + 0.5
    r = np.sqrt(k / n)
    th = k * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def _chol2(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lower Cholesky factors of (N, 2, 2) SPD matrices, closed form."""
    l11 = np.sqrt(np.maximum(s[:, 0, 0], 1e-300))
    l21 = s[:, 1, 0] / l11
    l22 = np.sqrt(np.maximum(s[:, 1, 1] - l21**2, 1e-300))
    out = np.zeros_like(s)
    out[:, 0, 0], out[:, 1, 0], out[:, 1, 1] = l11, l21, l22
    return out


def _inv2(s: NDArray[np.float64]) -> NDArray[np.float64]:
    det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
    out = np.empty_like(s)
    out[:, 0, 0], out[:, 1, 1] = s[:, 1, 1] / det, s[:, 0, 0] / det
    out[:, 0, 1], out[:, 1, 0] = -s[:, 0, 1] / det, -s[:, 1, 0] / det
    return out


def ellipse_iou(
    center_a: NDArray[np.float64],
    shape_a: NDArray[np.float64],
    center_b: NDArray[np.float64],
    shape_b: NDArray[np.float64],
    n_samples: int = 256,
) -> NDArray[np.float64]:
    """Intersection over union of pairs of ellipses, by deterministic sampling of both ellipses.

    The intersection area is estimated twice (fraction of A's samples inside B times |A|, and vice versa) and
    the two estimates averaged; with 256 samples the absolute error of the IoU is about 0.01.

    Args:
        center_a: (M, 2) centres of the first ellipses, pixels.
        shape_a: (M, 2, 2) their matrices Σ, pixels².
        center_b: (M, 2) centres of the second ellipses (paired with the first), pixels.
        shape_b: (M, 2, 2) their matrices Σ, pixels².
        n_samples: samples per ellipse.

    Returns:
        (M,) float64 IoU in [0, 1]; the overlap error of Mikolajczyk et al. is ``1 - IoU``.
    """
    ca, cb = np.asarray(center_a, np.float64), np.asarray(center_b, np.float64)
    sa, sb = np.asarray(shape_a, np.float64), np.asarray(shape_b, np.float64)
    if ca.shape[0] == 0:
        return np.zeros((0,))
    u = unit_disk_samples(n_samples)
    # A sample of ellipse 1 is p = c1 + L1 u (L1: Cholesky factor of Σ1); with e = c1 - c2 and S = Σ2⁻¹ its
    # quadratic form in ellipse 2 is q(u) = uᵀ(L1ᵀ S L1)u + 2 (L1ᵀ S e)ᵀu + eᵀ S e: six coefficients per pair
    # against six fixed functions of the samples, one matrix product for all pairs and samples.
    basis = np.stack([u[:, 0] ** 2, 2.0 * u[:, 0] * u[:, 1], u[:, 1] ** 2, 2.0 * u[:, 0], 2.0 * u[:, 1]])
    basis = np.vstack([basis, np.ones((1, u.shape[0]))])

    def frac_inside(
        c1: NDArray[np.float64], s1: NDArray[np.float64], c2: NDArray[np.float64], s2: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        l1 = _chol2(s1)
        a, b, d = l1[:, 0, 0], l1[:, 1, 0], l1[:, 1, 1]  # L1 = [[a, 0], [b, d]]
        inv = _inv2(s2)
        s00, s01, s11 = inv[:, 0, 0], inv[:, 0, 1], inv[:, 1, 1]
        e0, e1 = c1[:, 0] - c2[:, 0], c1[:, 1] - c2[:, 1]
        se0, se1 = s00 * e0 + s01 * e1, s01 * e0 + s11 * e1  # S e
        coef = np.empty((c1.shape[0], 6))
        # L1ᵀ S L1 (symmetric: three entries) and L1ᵀ S e.
        coef[:, 0] = a * a * s00 + 2.0 * a * b * s01 + b * b * s11
        coef[:, 1] = a * d * s01 + b * d * s11
        coef[:, 2] = d * d * s11
        coef[:, 3] = a * se0 + b * se1
        coef[:, 4] = d * se1
        coef[:, 5] = e0 * se0 + e1 * se1
        return np.asarray(np.count_nonzero(coef @ basis <= 1.0, axis=1) / u.shape[0], dtype=np.float64)

    area_a = np.pi * np.sqrt(np.maximum(sa[:, 0, 0] * sa[:, 1, 1] - sa[:, 0, 1] * sa[:, 1, 0], 0.0))
    area_b = np.pi * np.sqrt(np.maximum(sb[:, 0, 0] * sb[:, 1, 1] - sb[:, 0, 1] * sb[:, 1, 0], 0.0))
    inter = 0.5 * (frac_inside(ca, sa, cb, sb) * area_a + frac_inside(cb, sb, ca, sa) * area_b)
    inter = np.minimum(inter, np.minimum(area_a, area_b))
    union = area_a + area_b - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-300), 0.0)


# ---------------------------------------------------------------------------------------------------------------
# Detection
# ---------------------------------------------------------------------------------------------------------------


def as_grey_u8(image: NDArray[np.generic], name: str = "image") -> NDArray[np.uint8]:
    """An 8-bit single-channel copy/view of ``image`` ((H, W) or (H, W, 3) BGR, uint8/uint16/float in [0, 1]).

    Raises:
        InputError: the array is not a 2-D grey or 3-channel image, or is empty.
    """
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img[:, :, :3].astype(img.dtype, copy=False), cv2.COLOR_BGR2GRAY)
    if img.ndim != 2 or img.shape[0] < 8 or img.shape[1] < 8:
        raise InputError(
            name, f"expected a grey (H, W) or colour (H, W, 3) image of at least 8x8, got shape {img.shape}"
        )
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    if img.dtype == np.uint16:
        return np.ascontiguousarray((img >> 8).astype(np.uint8))
    if np.issubdtype(img.dtype, np.floating):
        f = np.nan_to_num(img.astype(np.float64), nan=0.0, posinf=1.0, neginf=0.0)
        scale = 255.0 if f.max(initial=0.0) <= 1.0 else 1.0
        return np.ascontiguousarray(np.clip(f * scale + 0.5, 0, 255).astype(np.uint8))
    raise InputError(name, f"unsupported image dtype {img.dtype}")


def _chained_tails(
    regions: list[NDArray[np.int32]] | tuple[NDArray[np.int32], ...], lens: NDArray[np.int64]
) -> NDArray[np.bool_]:
    """(N,) bool: region ``i`` is region ``i - 1``'s point list followed by more points.

    ``cv2.MSER`` grows a component by appending pixels to its list, and reports a nest of stable regions
    one after the other, so most point lists start with the whole previous list (checked exactly, byte for
    byte).
    """
    raw = [r.tobytes() for r in regions]
    chained = np.zeros(len(raw), dtype=bool)
    for i in range(1, len(raw)):
        chained[i] = lens[i] > lens[i - 1] and raw[i].startswith(raw[i - 1])
    return chained


def _moments_from_point_lists(
    regions: list[NDArray[np.int32]] | tuple[NDArray[np.int32], ...], grey: NDArray[np.uint8]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Centroid, ellipse matrix, area and mean grey of each point list (exact integer sums).

    A region that extends the previous region's list (:func:`_chained_tails`) only sums its new points and
    adds the previous region's sums; on MSER output that reads each pixel of a nest once instead of once per
    nested region (4-5x fewer points), with the same integer sums.
    """
    n_reg = len(regions)
    lens = np.fromiter((len(r) for r in regions), dtype=np.int64, count=n_reg)
    chained = _chained_tails(regions, lens)
    prev = np.concatenate([[0], lens[:-1]])
    tails = [r[prev[i] :] if chained[i] else r for i, r in enumerate(regions)]
    tail_lens = np.where(chained, lens - prev, lens)
    pts = np.concatenate(tails).reshape(-1, 2)
    # Exact integer sums: the per-pixel products fit int32 (coordinates < 46341), the sums are int64.
    x = np.ascontiguousarray(pts[:, 0], dtype=np.int32)
    y = np.ascontiguousarray(pts[:, 1], dtype=np.int32)
    starts = np.concatenate([[0], np.cumsum(tail_lens)[:-1]])
    # Sums along a chain: cumulative sums of the tails minus the cumulative sum before the chain's head.
    head = np.flatnonzero(~chained)
    chain = np.cumsum(~chained) - 1
    n = lens.astype(np.float64)

    def sums(v: NDArray[np.int32] | NDArray[np.uint8]) -> NDArray[np.float64]:
        cs = np.cumsum(np.add.reduceat(v, starts, dtype=np.int64))
        before = np.concatenate([[0], cs])[head]
        return (cs - before[chain]).astype(np.float64)

    mx, my = sums(x) / n, sums(y) / n
    # Centred second moments; the 1/12 term is the variance of a uniform pixel footprint (unit square).
    cxx = sums(x * x) / n - mx * mx + 1.0 / 12.0
    cyy = sums(y * y) / n - my * my + 1.0 / 12.0
    cxy = sums(x * y) / n - mx * my
    shape = np.empty((n_reg, 2, 2))
    shape[:, 0, 0], shape[:, 1, 1] = 4.0 * cxx, 4.0 * cyy
    shape[:, 0, 1] = shape[:, 1, 0] = 4.0 * cxy
    grey_sum = sums(np.take(grey.ravel(), y * grey.shape[1] + x))
    return np.stack([mx, my], axis=1), shape, n, grey_sum / n


class _StepClock:
    """CPU time (``time.thread_time``) of consecutive steps, in ms, added to a dict; inert without a dict."""

    def __init__(self, out: dict[str, float] | None) -> None:
        self.out = out
        self.t = time.thread_time() if out is not None else 0.0

    def step(self, name: str) -> None:
        if self.out is not None:
            now = time.thread_time()
            self.out[name] = self.out.get(name, 0.0) + 1e3 * (now - self.t)
            self.t = now


def _mser_candidates(
    grey: NDArray[np.uint8], cfg: RegionConfig, clock: _StepClock | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """MSER regions of ``grey`` as (centre, ellipse matrix, area, mean grey), in the pixels of ``grey``.

    With ``cfg.mser_upsample`` = s > 1 the extremal regions are found on the bilinearly resized image: their
    boundaries then follow the image between pixel centres (every pixel of ``grey`` is split into s² samples),
    so small regions are measured at finer area steps. The moments are mapped back with the pixel-centre
    convention of ``cv2.resize`` (``x = (x_s + 1/2) / s - 1/2``), areas and ellipse matrices divided by s²;
    the area limits are applied in the pixels of ``grey``.
    """
    h, w = grey.shape
    img, f = grey, 1.0
    if cfg.mser_upsample != 1.0:
        uw, uh = int(round(cfg.mser_upsample * w)), int(round(cfg.mser_upsample * h))
        img = cv2.resize(grey, (uw, uh), interpolation=cv2.INTER_LINEAR)
        f = w / uw  # pixels of grey per pixel of the resized image
    area_scale = 1.0 / (f * f)
    min_area = max(1, int(round(cfg.min_area_px * area_scale)))
    max_area = max(min_area + 1, int(cfg.max_area_frac * h * w * area_scale))
    # A fresh detector per call: cv2.MSER objects are not safe to share between threads.
    mser = cv2.MSER_create(
        delta=cfg.mser_delta,
        min_area=min_area,
        max_area=max_area,
        max_variation=cfg.mser_max_variation,
        min_diversity=cfg.mser_min_diversity,
    )
    regions, _ = mser.detectRegions(img)
    if clock is not None:
        clock.step("mser")
    if len(regions) == 0:
        z = np.zeros((0,))
        return np.zeros((0, 2)), np.zeros((0, 2, 2)), z, z
    center, shape, area, mean_grey = _moments_from_point_lists(regions, img)
    if img is not grey:
        center = center * f + 0.5 * (f - 1.0)
        shape *= f * f
        area *= f * f
    return center, shape, area, mean_grey


def _graph_candidates(
    grey: NDArray[np.uint8], cfg: RegionConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    seg = cv2.ximgproc.segmentation.createGraphSegmentation(
        sigma=cfg.graph_sigma, k=cfg.graph_k, min_size=cfg.min_area_px
    )
    labels = seg.processImage(grey).ravel()
    n_lab = int(labels.max()) + 1
    h, w = grey.shape
    yy, xx = np.mgrid[0:h, 0:w]
    x, y = xx.ravel().astype(np.float64), yy.ravel().astype(np.float64)
    n = np.bincount(labels, minlength=n_lab).astype(np.float64)
    mx, my = np.bincount(labels, x, n_lab) / n, np.bincount(labels, y, n_lab) / n
    cxx = np.bincount(labels, x * x, n_lab) / n - mx * mx + 1.0 / 12.0
    cyy = np.bincount(labels, y * y, n_lab) / n - my * my + 1.0 / 12.0
    cxy = np.bincount(labels, x * y, n_lab) / n - mx * my
    shape = np.empty((n_lab, 2, 2))
    shape[:, 0, 0], shape[:, 1, 1] = 4.0 * cxx, 4.0 * cyy
    shape[:, 0, 1] = shape[:, 1, 0] = 4.0 * cxy
    mean_grey = np.bincount(labels, grey.ravel().astype(np.float64), n_lab) / n
    return np.stack([mx, my], axis=1), shape, n, mean_grey


def _ring_mean(
    grey: NDArray[np.uint8],
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    scale: float,
    n_angles: int = 24,
) -> NDArray[np.float64]:
    """Mean grey on the ellipse scaled by ``scale`` (bilinear samples at ``n_angles`` angles)."""
    th = np.linspace(0.0, 2.0 * np.pi, n_angles, endpoint=False)
    cx, cy = np.cos(th)[None, :] * scale, np.sin(th)[None, :] * scale
    chol = _chol2(shape)
    # Points c + L (cos, sin)·scale, (M, n_angles) per coordinate (explicit products: einsum is slower).
    mapx = (center[:, 0, None] + (chol[:, 0, 0, None] * cx + chol[:, 0, 1, None] * cy)).astype(np.float32)
    mapy = (center[:, 1, None] + (chol[:, 1, 0, None] * cx + chol[:, 1, 1, None] * cy)).astype(np.float32)
    vals = cv2.remap(grey, mapx, mapy, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.asarray(vals, dtype=np.float64).mean(axis=1)


def overlapping_pairs(
    center_px: NDArray[np.float64], shape_px2: NDArray[np.float64], iou_min: float
) -> OverlapPairs:
    """All pairs of ellipses whose intersection over union exceeds ``iou_min``.

    Only pairs that can reach that IoU are sampled: the area ratio must exceed ``iou_min`` (IoU <= small/large
    area), the centres must be closer than the sum of the major axes, and their Mahalanobis offset in the larger
    ellipse's metric must be below ``2 (1 - iou_min)``; the IoU itself is sampled (:func:`ellipse_iou`, 64
    samples).

    Args:
        center_px: (N, 2) centres, pixels.
        shape_px2: (N, 2, 2) ellipse matrices, pixels².
        iou_min: IoU threshold in (0, 1).

    Returns:
        ``(i, j, iou)``: (P,) indices of the two ellipses of each pair (each unordered pair once) and (P,) their
        IoU, every one above ``iou_min``.
    """
    n = center_px.shape[0]
    area = np.sqrt(np.maximum(shape_px2[:, 0, 0] * shape_px2[:, 1, 1] - shape_px2[:, 0, 1] ** 2, 0.0))
    major = ellipse_axes(shape_px2)[0][:, 0]
    # Candidate pairs (i < j): IoU <= small/large area, so the log areas differ by less than -log(iou_min),
    # and the centres of overlapping ellipses are closer than major_i + major_j. Regions sorted by log area
    # make the first condition a band: for sorted position p, the positions q > p up to the first one with
    # la[q] - la[p] >= max_gap (a slightly wider range from searchsorted, then the exact test).
    log_area = np.log(np.maximum(area, 1e-300))
    by_area = np.argsort(log_area, kind="stable")
    la = log_area[by_area]
    max_gap = -np.log(iou_min)
    pos = np.arange(n)
    hi = np.searchsorted(la, la + max_gap * (1.0 + 1e-9) + 1e-9, side="right")
    count = np.maximum(hi - pos - 1, 0)
    p_s = np.repeat(pos, count)
    q_s = p_s + 1 + (np.arange(p_s.size) - np.repeat(np.cumsum(count) - count, count))
    band = la[q_s] - la[p_s] < max_gap
    p_s, q_s = p_s[band], q_s[band]
    # Centre distance test on the area-sorted coordinates (contiguous gathers).
    xs, ys, ms = center_px[by_area, 0], center_px[by_area, 1], major[by_area]
    dx, dy, reach = xs[p_s] - xs[q_s], ys[p_s] - ys[q_s], ms[p_s] + ms[q_s]
    near = dx * dx + dy * dy < reach * reach
    ii, jj = by_area[p_s[near]], by_area[q_s[near]]
    # Necessary condition before the sampled IoU: two discs of radius r offset by δ have IoU < t once
    # δ > 2 (1 - t) r; measured in the metric of the larger ellipse (the smaller Mahalanobis offset).
    big = np.where(area[ii] >= area[jj], ii, jj)
    inv = _inv2(shape_px2[big])
    dlt = center_px[ii] - center_px[jj]
    maha2 = (
        inv[:, 0, 0] * dlt[:, 0] ** 2
        + 2 * inv[:, 0, 1] * dlt[:, 0] * dlt[:, 1]
        + inv[:, 1, 1] * dlt[:, 1] ** 2
    )
    close = maha2 <= (2.0 * (1.0 - iou_min)) ** 2
    ii, jj = ii[close], jj[close]
    iou = ellipse_iou(center_px[ii], shape_px2[ii], center_px[jj], shape_px2[jj], n_samples=64)
    over = iou > iou_min
    return ii[over].astype(np.intp), jj[over].astype(np.intp), iou[over]


def _greedy_keep(order: NDArray[np.intp], ii: NDArray[np.intp], jj: NDArray[np.intp]) -> NDArray[np.intp]:
    """Greedy suppression over conflicting pairs: visiting ``order`` (best first), a region is dropped iff a
    region it conflicts with (``ii[k]``, ``jj[k]``) was visited before it and kept. Returns the kept indices in
    visiting order."""
    n = order.shape[0]
    rank = np.empty(n, dtype=np.intp)
    rank[order] = np.arange(n)
    better, worse = np.where(rank[ii] < rank[jj], ii, jj), np.where(rank[ii] < rank[jj], jj, ii)
    # Pairs by the rank of their worse region: when a region's pairs come up, every better region's fate is
    # already settled (it was the worse region of earlier pairs, or of none and kept).
    by_rank = np.argsort(rank[worse], kind="stable")
    kept = [True] * n
    for w_i, b_i in zip(worse[by_rank].tolist(), better[by_rank].tolist(), strict=True):
        if kept[b_i]:
            kept[w_i] = False
    keep = np.asarray(kept, dtype=bool)
    return order[keep[order]].astype(np.intp)


def suppress_nested(
    center_px: NDArray[np.float64],
    shape_px2: NDArray[np.float64],
    score: NDArray[np.float64],
    iou_max: float,
    pairs: OverlapPairs | None = None,
) -> NDArray[np.intp]:
    """Greedy non-maximum suppression of overlapping ellipses.

    Regions are visited by decreasing ``score``; a region is kept unless a kept region overlaps it with an
    intersection over union above ``iou_max`` (pairs from :func:`overlapping_pairs`).

    Args:
        center_px: (N, 2) centres, pixels.
        shape_px2: (N, 2, 2) ellipse matrices, pixels².
        score: (N,) larger is better.
        iou_max: IoU above which the worse region is dropped.
        pairs: precomputed :func:`overlapping_pairs` output at an IoU threshold <= ``iou_max`` (optional).

    Returns:
        (K,) indices of the kept regions, in decreasing score order.
    """
    n = center_px.shape[0]
    if n == 0:
        return np.zeros((0,), dtype=np.intp)
    order = np.argsort(-score, kind="stable")
    if iou_max >= 1.0:
        return order.astype(np.intp)
    ii, jj, iou = pairs if pairs is not None else overlapping_pairs(center_px, shape_px2, iou_max)
    over = iou > iou_max
    return _greedy_keep(order, ii[over], jj[over])


def nest_persistence(
    center_px: NDArray[np.float64],
    shape_px2: NDArray[np.float64],
    polarity: NDArray[np.int8],
    nest_iou: float,
    pairs: OverlapPairs | None = None,
) -> NDArray[np.int64]:
    """Persistence of each extremal region: how many regions of its nest are nearly the same region.

    MSER reports a blob once per stable threshold range, as a chain of nested regions; a blob whose region
    barely changes over many grey levels comes out as many near-identical members. The persistence of region
    ``i`` is ``1 + #{j : polarity_j = polarity_i, IoU(i, j) > nest_iou}``: 1 for a region stable at one level
    only, large for a blob that keeps its shape over a long range of thresholds (a discrete measure of the
    stability that MSER maximises, Matas et al. 2002).

    Args:
        center_px: (N, 2) centres, pixels.
        shape_px2: (N, 2, 2) ellipse matrices, pixels².
        polarity: (N,) +1 bright / -1 dark regions.
        nest_iou: IoU above which two regions of one polarity count as the same region.
        pairs: precomputed :func:`overlapping_pairs` output at an IoU threshold <= ``nest_iou`` (optional).

    Returns:
        (N,) int64 persistence >= 1.
    """
    n = center_px.shape[0]
    ii, jj, iou = pairs if pairs is not None else overlapping_pairs(center_px, shape_px2, nest_iou)
    same = (iou > nest_iou) & (polarity[ii] == polarity[jj])
    return 1 + np.bincount(ii[same], minlength=n) + np.bincount(jj[same], minlength=n)


def detect_regions(
    image: NDArray[np.generic], cfg: RegionConfig | None = None, *, timings_ms: dict[str, float] | None = None
) -> EllipseRegions:
    """Detect distinguished regions in one (rectified) image and describe them as moment ellipses.

    Args:
        image: (H, W) grey or (H, W, 3) BGR image; uint8, uint16 or float in [0, 1].
        cfg: detection parameters; defaults to ``RegionConfig()``.
        timings_ms: when given, the CPU time of the calling thread per step is added to it, ms: ``mser``
            (the detector itself; ``graph`` for the graph segmentation), ``moments`` (ellipses of the point
            lists), ``filters`` (size, shape, border and ring contrast), ``suppress`` (nested suppression).

    Returns:
        The kept regions, sorted by decreasing |contrast|. A flat (e.g. black) image gives no regions.

    Raises:
        InputError: the array is not an image.
    """
    cfg = cfg or RegionConfig()
    clock = _StepClock(timings_ms)
    grey = as_grey_u8(image)
    h, w = grey.shape
    if int(grey.max()) - int(grey.min()) < 2:
        return EllipseRegions.empty((w, h))
    if cfg.detector == "mser":
        center, shape, area, mean_in = _mser_candidates(grey, cfg, clock)
        clock.step("moments")
    else:
        center, shape, area, mean_in = _graph_candidates(grey, cfg)
        clock.step("graph")
    n_cand = center.shape[0]
    if n_cand == 0:
        return EllipseRegions.empty((w, h))
    axes, _ = ellipse_axes(shape)
    major, minor = axes[:, 0], axes[:, 1]
    fill = area / np.maximum(np.pi * major * minor, 1e-12)
    half_w, half_h = np.sqrt(shape[:, 0, 0]), np.sqrt(shape[:, 1, 1])
    b = cfg.border_px
    inside = (
        (center[:, 0] - half_w >= b)
        & (center[:, 0] + half_w <= w - 1 - b)
        & (center[:, 1] - half_h >= b)
        & (center[:, 1] + half_h <= h - 1 - b)
    )
    keep = (
        inside
        & (area >= cfg.min_area_px)
        & (area <= cfg.max_area_frac * h * w)
        & (minor >= cfg.min_minor_px)
        & (minor >= cfg.min_axis_ratio * major)
        & (fill >= cfg.min_fill)
    )
    center, shape, area, mean_in = center[keep], shape[keep], area[keep], mean_in[keep]
    contrast = (
        mean_in - _ring_mean(grey, center, shape, cfg.ring_scale) if center.shape[0] else np.zeros((0,))
    )
    strong = np.abs(contrast) >= cfg.min_contrast
    center, shape, area, contrast = center[strong], shape[strong], area[strong], contrast[strong]
    clock.step("filters")
    pairs = None
    if cfg.nms_keep == "persistence" and center.shape[0]:
        # Most persistent first (nest_persistence), ties by |contrast| (the second term stays below 1): each
        # nest is represented by the member most of its members agree with. One pair search serves both.
        pairs = overlapping_pairs(center, shape, min(cfg.nms_iou, cfg.nest_iou))
        polarity = np.where(contrast >= 0.0, 1, -1).astype(np.int8)
        persistence = nest_persistence(center, shape, polarity, cfg.nest_iou, pairs)
        score = persistence + np.abs(contrast) / (1.0 + float(np.abs(contrast).max()))
    else:
        score = {"largest": area, "smallest": -area}.get(cfg.nms_keep, np.abs(contrast))
    idx = suppress_nested(center, shape, score, cfg.nms_iou, pairs)
    # Cap the count by contrast, whatever decided within nests.
    idx = idx[np.argsort(-np.abs(contrast[idx]), kind="stable")][: cfg.max_regions]
    clock.step("suppress")
    logger.debug("regions: %d candidates, %d after filters, %d kept", n_cand, int(strong.sum()), idx.size)
    return EllipseRegions(
        center_px=center[idx],
        shape_px2=shape[idx],
        area_px=area[idx],
        contrast=contrast[idx],
        image_size=(w, h),
    )


def plain_mser_regions(image: NDArray[np.generic]) -> EllipseRegions:
    """Reference detector: OpenCV MSER with its default parameters, moment ellipses, no filtering.

    Used to compare the filtered detector with (docs/frontend.md); ``contrast`` is left at zero.
    """
    grey = as_grey_u8(image)
    h, w = grey.shape
    regions, _ = cv2.MSER_create().detectRegions(grey)
    if len(regions) == 0:
        return EllipseRegions.empty((w, h))
    center, shape, area, _ = _moments_from_point_lists(regions, grey)
    return EllipseRegions(center, shape, area, np.zeros_like(area), image_size=(w, h))
