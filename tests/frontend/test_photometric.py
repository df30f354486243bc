"""Contrast normalisation before detection: unchanged well-exposed images, stretched low-contrast ones, noise
kept where the detector's thresholds were chosen."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision_submaps.core.errors import ConfigError
from vision_submaps.datasets.degrade import reduce_contrast
from vision_submaps.frontend.photometric import (
    ContrastConfig,
    noise_sigma,
    normalise_contrast,
    percentile_spread,
)
from vision_submaps.frontend.regions import detect_regions


def blobs(seed: int = 0, size: tuple[int, int] = (480, 640), scale_px: float = 6.0) -> np.ndarray:
    """A well-exposed texture: smoothed white noise (blobs of about ``scale_px``) at σ 50 grey levels about
    mid-grey (a 1st-99th percentile spread of about 235 levels), plus σ 0.8 sensor noise."""
    rng = np.random.default_rng(seed)
    t = cv2.GaussianBlur(rng.normal(0.0, 1.0, size), (0, 0), scale_px)
    t = (t - t.mean()) / t.std()
    return np.clip(np.rint(128.0 + 50.0 * t + rng.normal(0.0, 0.8, size)), 0, 255).astype(np.uint8)


def test_well_exposed_image_is_passed_through() -> None:
    img = blobs()
    assert percentile_spread(img)[0] >= ContrastConfig().spread
    out, gain = normalise_contrast(img)
    assert out is img and gain == 1.0


def test_low_contrast_image_is_stretched_to_the_reference_spread() -> None:
    img = blobs()
    low = reduce_contrast(img, 4.0, 0.0, np.random.default_rng(0))
    spread, _ = percentile_spread(low)
    out, gain = normalise_contrast(low)
    assert gain == pytest.approx(200.0 / spread)
    assert percentile_spread(out)[0] == pytest.approx(200.0, abs=6.0)
    off, g_off = normalise_contrast(low, ContrastConfig(enabled=False))
    assert off is low and g_off == 1.0
    flat = np.full((64, 64), 120, np.uint8)
    flat[10:20, 10:20] = 121  # nearly flat: the gain stops at max_gain
    assert normalise_contrast(flat)[1] == ContrastConfig().max_gain


def test_noise_estimate_and_noise_after_the_stretch() -> None:
    """Immerkær's estimate is within 10 % of the true σ on a structured image; the stretched image's noise is
    smoothed back to about max_noise instead of growing with the gain."""
    rng = np.random.default_rng(3)
    clean = cv2.GaussianBlur(blobs(1).astype(np.float64), (0, 0), 1.5)  # noise-free to well below 0.5 levels
    for sigma in (2.0, 4.0):
        noisy = np.clip(np.rint(clean + rng.normal(0.0, sigma, clean.shape)), 0, 255).astype(np.uint8)
        assert noise_sigma(noisy) == pytest.approx(sigma, rel=0.1)
    low = reduce_contrast(blobs(1), 4.0, 1.5, rng)
    out, gain = normalise_contrast(low)
    assert gain > 3.0  # 1.5 levels of noise would become > 4.5 levels
    assert noise_sigma(out) < 1.2 * ContrastConfig().max_noise


def test_regions_of_a_low_contrast_image_come_back() -> None:
    """At 1/4 contrast with noise σ 1.5 the fixed grey-level thresholds find almost nothing in the texture
    (0 of 371 regions when written); after normalisation more than half come back (211: the smoothing that
    keeps the amplified noise at 2 levels costs the smallest blobs). On EuRoC V1_01 micro the pipeline keeps
    86-87 % of its stereo landmarks (benchmarks/bench_low_contrast.py, docs/frontend.md)."""
    img = blobs(2)
    n_orig = len(detect_regions(img))
    low = reduce_contrast(img, 4.0, 1.5, np.random.default_rng(5))
    n_raw = len(detect_regions(low))
    n_norm = len(detect_regions(normalise_contrast(low)[0]))
    assert n_orig >= 100
    assert n_raw < 0.1 * n_orig
    assert n_norm >= 0.5 * n_orig


@pytest.mark.parametrize(
    "kwargs", [{"spread": 0.0}, {"spread": 300.0}, {"max_gain": 0.5}, {"max_noise": 0.0}]
)
def test_bad_contrast_settings_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match="contrast config"):
        ContrastConfig(**kwargs)
