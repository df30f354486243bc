"""Contrast normalisation of the images before region detection: thresholds relative to the image's own
contrast and noise.

The region detector's settings are grey levels: MSER's stability step (``mser_delta`` 5) and the ring contrast
(``min_contrast`` 10) were chosen on well-exposed 8-bit images, whose intensities span most of the range with a
noise of one or two grey levels. On a white wall under soft light, or a camera whose exposure leaves the image
dim, the same structure spans a quarter of the range: a region that stands out by 40 levels in a textured lab
stands out by 10 there, and the fixed thresholds reject it. Rather than every threshold becoming a multiple of
a per-image statistic, the image is brought to the contrast the thresholds were chosen for:

1. **Contrast**: the spread between the 1st and 99th percentiles of the grey levels (a robust range; the few
   specular or black pixels do not count). An image whose spread is below ``spread`` (200 of 255 levels) is
   stretched linearly about its median by ``gain = spread / measured``, at most ``max_gain``; an image at or
   above it is passed through unchanged, so well-exposed images give exactly the regions they gave before.
2. **Noise**: the stretch multiplies the sensor noise by the same gain. The noise is estimated per image
   (Immerkær 1996: the mean absolute response to the Laplacian-difference mask, which cancels image structure
   to second order); when ``gain x noise`` exceeds ``max_noise`` (2 grey levels, the noise of the images the
   thresholds were chosen on) the image is first smoothed by a Gaussian whose white-noise reduction
   ``1 / (2 sqrt(pi) sigma)`` brings it back there. Otherwise MSER's stability test would fragment every region
   on the amplified noise. An image whose own noise (or fine texture, which the estimate partly counts as
   noise) is above ``max_noise`` is smoothed only back to its own level, never below it.

Each image of a pair is normalised on its own statistics (the two views of a rectified pair see the same
scene and get nearly the same gain; the NCC refinement and the unit-norm descriptors are insensitive to the
small difference), so the right image can be normalised where it is detected, ahead of its pair.

Measured on EuRoC V1_01 micro at 1/4 contrast plus noise (``benchmarks/bench_low_contrast.py``): see
``docs/frontend.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError
from vision_submaps.core.types import THUMBNAIL_WIDTH_PX, Thumbnail

#: Immerkær's noise mask: the difference of two Laplacians, zero on any locally quadratic intensity.
_NOISE_MASK = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float32)


@dataclass(frozen=True)
class ContrastConfig:
    """Contrast normalisation before detection (:mod:`vision_submaps.frontend.photometric`)."""

    enabled: bool = True  # stretch low-contrast images before detection (off: images as read)
    spread: float = (
        200.0  # grey levels between the 1st and 99th percentiles below which an image is stretched
    )
    max_gain: float = 8.0  # the largest stretch (a nearly flat image is not made of noise)
    max_noise: float = 2.0  # grey levels; a stretched image whose noise would exceed this is smoothed first

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset({"max_gain", "max_noise"})

    def __post_init__(self) -> None:
        if not 0.0 < float(self.spread) <= 255.0:
            raise ConfigError(f"contrast config: spread must be in (0, 255], got {self.spread}")
        if not float(self.max_gain) >= 1.0:
            raise ConfigError(f"contrast config: max_gain must be >= 1, got {self.max_gain}")
        if not float(self.max_noise) > 0.0:
            raise ConfigError(f"contrast config: max_noise must be > 0, got {self.max_noise}")


def percentile_spread(grey: NDArray[np.uint8]) -> tuple[float, float]:
    """The 1st-99th percentile spread and the median of an 8-bit image, grey levels (from its histogram)."""
    hist = cv2.calcHist([grey], [0], None, [256], [0, 256]).ravel()
    cdf = np.cumsum(hist) / max(float(hist.sum()), 1.0)
    lo, med, hi = (int(np.searchsorted(cdf, q)) for q in (0.01, 0.5, 0.99))
    return float(hi - lo), float(med)


def noise_sigma(grey: NDArray[np.uint8]) -> float:
    """Standard deviation of the image noise, grey levels (Immerkær 1996, "Fast noise variance estimation")."""
    h, w = grey.shape
    if h < 3 or w < 3:
        return 0.0
    r = cv2.filter2D(grey.astype(np.float32), -1, _NOISE_MASK, borderType=cv2.BORDER_REPLICATE)[1:-1, 1:-1]
    return float(math.sqrt(math.pi / 2.0) * float(np.abs(r).mean()) / 6.0)


def normalise_contrast(
    grey: NDArray[np.uint8], cfg: ContrastConfig | None = None
) -> tuple[NDArray[np.uint8], float]:
    """The image at the contrast the detector's thresholds were chosen for, and the gain applied.

    Args:
        grey: (H, W) uint8 image.
        cfg: normalisation settings.

    Returns:
        The image (``grey`` itself when it is not stretched) and the gain (1.0 when not stretched).
    """
    cfg = cfg or ContrastConfig()
    if not cfg.enabled:
        return grey, 1.0
    spread, median = percentile_spread(grey)
    if spread >= cfg.spread:
        return grey, 1.0
    gain = min(cfg.spread / max(spread, 1.0), cfg.max_gain)
    img = grey.astype(np.float32)
    sigma_n = noise_sigma(grey)
    # Never smoother than the image was: a noisy image (or one whose fine texture the estimate counts as noise)
    # keeps its own level, only the stretch's amplification of it is taken back.
    target = max(cfg.max_noise, sigma_n)
    if gain * sigma_n > target:
        img = cv2.GaussianBlur(img, (0, 0), gain * sigma_n / (2.0 * math.sqrt(math.pi) * target))
    out = np.clip(np.rint(128.0 + gain * (img - median)), 0, 255).astype(np.uint8)
    return out, float(gain)


def make_thumbnail(grey: NDArray[np.uint8]) -> Thumbnail:
    """The :class:`Thumbnail` of a grey image (area averaging)."""
    h, w = grey.shape[:2]
    tw = min(THUMBNAIL_WIDTH_PX, w)
    th = max(1, round(h * tw / w))
    return Thumbnail(cv2.resize(grey, (tw, th), interpolation=cv2.INTER_AREA), tw / w, th / h)
