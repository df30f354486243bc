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

Every region becomes an ellipse with the same first and second moments as its pixel set (the ellipse convention
of :mod:`vision_submaps.frontend.ellipses`), then the regions are kept by size, compactness (fill ratio) and
contrast against a ring just outside them, and nested near-duplicates (MSER returns chains of nested regions)
are suppressed greedily by ellipse overlap, keeping one per nest (:mod:`vision_submaps.frontend.suppression`).

Experimental, for speed (``RegionConfig.mser_upsample`` < 1, measured in docs/frontend.md): MSER runs on the
reduced image (a quarter of the pixels at 0.5), and with ``full_res_regions`` each kept region is measured
again at full size: the full-size pixels beyond the grey level MSER chose, grown from the region's most
extreme pixel (:func:`~vision_submaps.frontend.extremal.remeasure_full_res`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import ClassVar

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError, InputError

from .ellipses import chol2, ellipse_axes
from .extremal import remeasure_full_res
from .suppression import nest_persistence, overlapping_pairs, suppress_nested

logger = logging.getLogger(__name__)

DETECTORS = ("mser", "graph")
NMS_KEEP = ("contrast", "largest", "smallest", "persistence")


@dataclass(frozen=True)
class RegionConfig:
    """Parameters of region detection and filtering (one stage config; the defaults were chosen by measurement,
    docs/frontend.md)."""

    detector: str = "mser"  # "mser" (extremal regions) or "graph" (merged over-segmentation)
    mser_delta: int = 5  # MSER stability step, grey levels
    mser_max_variation: float = 0.25  # MSER: max relative area change over ±delta grey levels
    mser_min_diversity: float = 0.2  # MSER: min relative area difference between a region and its parent
    mser_upsample: float = 1.0  # MSER on the image resized by this factor (bilinear), in [0.5, 4]; cost ~ s²
    full_res_regions: bool = False  # mser_upsample < 1: kept regions measured again at full size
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

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {
            "detector",
            "graph_sigma",
            "graph_k",
            "mser_min_diversity",
            "mser_upsample",
            "full_res_regions",
            "ring_scale",
            "border_px",
            "nms_iou",
            "nms_keep",
            "nest_iou",
            "min_axis_ratio",
            "min_fill",
            "min_minor_px",
        }
    )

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
        if not (0.5 <= self.mser_upsample <= 4.0):
            raise ConfigError(f"RegionConfig.mser_upsample must be in [0.5, 4], got {self.mser_upsample}")
        if self.full_res_regions and (self.detector != "mser" or self.mser_upsample >= 1.0):
            raise ConfigError(
                "RegionConfig.full_res_regions measures again at full size the regions MSER found on a reduced "
                f"image: it needs detector 'mser' and mser_upsample < 1 (got {self.detector!r}, "
                f"{self.mser_upsample})"
            )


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


@dataclass(frozen=True)
class _PointLists:
    """MSER's output: one (k, 1, 2) int32 point list per region, in the pixels of the image it ran on."""

    regions: tuple[NDArray[np.int32], ...] | list[NDArray[np.int32]]
    image: NDArray[np.uint8]


def _mser_candidates(
    grey: NDArray[np.uint8], cfg: RegionConfig, clock: _StepClock | None = None
) -> tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    _PointLists,
]:
    """MSER regions of ``grey`` as (centre, ellipse matrix, area, mean grey), in the pixels of ``grey``, and
    the point lists they were measured from.

    With ``cfg.mser_upsample`` = s > 1 the extremal regions are found on the bilinearly resized image: their
    boundaries then follow the image between pixel centres (every pixel of ``grey`` is split into s² samples),
    so small regions are measured at finer area steps. With s < 1 (down to 0.5: each pixel of the resized image
    averages 2x2 pixels of ``grey``) the detector runs on s² of the pixels, and the regions are measured on that
    coarser grid. The moments are mapped back with the pixel-centre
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
    lists = _PointLists(regions, img)
    if len(regions) == 0:
        z = np.zeros((0,))
        return np.zeros((0, 2)), np.zeros((0, 2, 2)), z, z, lists
    center, shape, area, mean_grey = _moments_from_point_lists(regions, img)
    if img is not grey:
        center = center * f + 0.5 * (f - 1.0)
        shape *= f * f
        area *= f * f
    return center, shape, area, mean_grey, lists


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
    chol = chol2(shape)
    # Points c + L (cos, sin)·scale, (M, n_angles) per coordinate (explicit products: einsum is slower).
    mapx = (center[:, 0, None] + (chol[:, 0, 0, None] * cx + chol[:, 0, 1, None] * cy)).astype(np.float32)
    mapy = (center[:, 1, None] + (chol[:, 1, 0, None] * cx + chol[:, 1, 1, None] * cy)).astype(np.float32)
    vals = cv2.remap(grey, mapx, mapy, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.asarray(vals, dtype=np.float64).mean(axis=1)


def _shape_filter(
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    area: NDArray[np.float64],
    image_size: tuple[int, int],
    cfg: RegionConfig,
) -> NDArray[np.bool_]:
    """(N,) bool: the candidates inside the image border with the size and compactness of ``cfg``."""
    w, h = image_size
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
    return (
        inside
        & (area >= cfg.min_area_px)
        & (area <= cfg.max_area_frac * h * w)
        & (minor >= cfg.min_minor_px)
        & (minor >= cfg.min_axis_ratio * major)
        & (fill >= cfg.min_fill)
    )


def _filtered(
    grey: NDArray[np.uint8],
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    area: NDArray[np.float64],
    mean_in: NDArray[np.float64],
    cfg: RegionConfig,
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The regions that pass the size, shape and border tests and the ring contrast test: their indices and
    their contrasts (mean grey inside minus the mean of the ring just outside)."""
    h, w = grey.shape
    sel = np.flatnonzero(_shape_filter(center, shape, area, (w, h), cfg))
    if sel.size == 0:
        return sel, np.zeros((0,))
    contrast = mean_in[sel] - _ring_mean(grey, center[sel], shape[sel], cfg.ring_scale)
    strong = np.abs(contrast) >= cfg.min_contrast
    return sel[strong], contrast[strong]


def detect_regions(
    image: NDArray[np.generic], cfg: RegionConfig | None = None, *, timings_ms: dict[str, float] | None = None
) -> EllipseRegions:
    """Detect distinguished regions in one (rectified) image and describe them as moment ellipses.

    Args:
        image: (H, W) grey or (H, W, 3) BGR image; uint8, uint16 or float in [0, 1].
        cfg: detection parameters; defaults to ``RegionConfig()``.
        timings_ms: when given, the CPU time of the calling thread per step is added to it, ms: ``mser``
            (the detector itself; ``graph`` for the graph segmentation), ``moments`` (ellipses of the point
            lists), ``filters`` (size, shape, border and ring contrast), ``suppress`` (nested suppression),
            ``full_res`` (with ``full_res_regions``: the regions measured again at full size).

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
    lists = None
    if cfg.detector == "mser":
        center, shape, area, mean_in, lists = _mser_candidates(grey, cfg, clock)
        clock.step("moments")
    else:
        center, shape, area, mean_in = _graph_candidates(grey, cfg)
        clock.step("graph")
    n_cand = center.shape[0]
    if n_cand == 0:
        return EllipseRegions.empty((w, h))
    candidates = (center, shape, area, mean_in)
    sel, contrast = _filtered(grey, center, shape, area, mean_in, cfg)  # sel: indices of the candidates
    center, shape, area = center[sel], shape[sel], area[sel]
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
    logger.debug("regions: %d candidates, %d after filters, %d kept", n_cand, sel.size, idx.size)
    center, shape, area, contrast = center[idx], shape[idx], area[idx], contrast[idx]
    if cfg.full_res_regions and lists is not None:
        # The kept regions measured again in the full image, then filtered again by size, shape and contrast.
        kept = sel[idx]
        center, shape, area, mean_in = remeasure_full_res(
            grey,
            lists.image,
            [lists.regions[i] for i in kept],
            contrast >= 0.0,
            (candidates[0][kept], candidates[1][kept], candidates[2][kept], candidates[3][kept]),
        )
        ok, contrast = _filtered(grey, center, shape, area, mean_in, cfg)
        order = np.argsort(-np.abs(contrast), kind="stable")
        ok, contrast = ok[order], contrast[order]
        center, shape, area = center[ok], shape[ok], area[ok]
        clock.step("full_res")
    return EllipseRegions(
        center_px=center, shape_px2=shape, area_px=area, contrast=contrast, image_size=(w, h)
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
