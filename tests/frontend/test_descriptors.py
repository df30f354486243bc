"""RootSIFT descriptors of affine-normalised regions: shapes, norms, LAFs and affine/rotation invariance."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision_submaps.core.errors import ConfigError, InputError
from vision_submaps.frontend.descriptors import DescriptorConfig, RegionDescriptor, describe_regions
from vision_submaps.frontend.regions import detect_regions


def textured(seed: int = 0, size: tuple[int, int] = (480, 640)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, (size[0] // 8, size[1] // 8)).astype(np.float32)
    img = cv2.resize(noise, (size[1], size[0]), interpolation=cv2.INTER_CUBIC)
    for _ in range(60):
        c = (int(rng.uniform(40, size[1] - 40)), int(rng.uniform(40, size[0] - 40)))
        ax = (int(rng.uniform(6, 20)), int(rng.uniform(4, 12)))
        cv2.ellipse(img, c, ax, float(rng.uniform(0, 180)), 0, 360, float(rng.choice([10, 245])), -1)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_shape_dtype_norm() -> None:
    img = textured()
    reg = detect_regions(img)
    desc = describe_regions(img, reg.center_px, reg.shape_px2)
    assert isinstance(desc, np.ndarray)
    assert desc.shape == (len(reg), 128) and desc.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(desc, axis=1), 1.0, atol=1e-5)
    assert desc.min() >= 0.0  # RootSIFT: square roots of non-negative histogram mass


def test_empty_and_bad_inputs() -> None:
    d = RegionDescriptor()
    assert d.describe(textured(), np.zeros((0, 2)), np.zeros((0, 2, 2))).shape == (0, 128)
    with pytest.raises(InputError):
        d.describe(textured().astype(np.float32), np.zeros((1, 2)), np.eye(2)[None])
    with pytest.raises(InputError):
        d.describe(textured(), np.zeros((2, 2)), np.eye(2)[None])
    with pytest.raises(ConfigError):
        DescriptorConfig(measurement_scale=0.0)
    with pytest.raises(ConfigError):
        RegionDescriptor(DescriptorConfig(device="no-such-device"))


def test_laf_covers_scaled_ellipse() -> None:
    d = RegionDescriptor(DescriptorConfig(measurement_scale=3.0))
    shape = np.array([[[40.0, 12.0], [12.0, 9.0]]])
    laf = d.lafs(np.array([[100.0, 80.0]]), shape)
    a = laf[0, :, :2]
    np.testing.assert_allclose(a @ a.T, 9.0 * shape[0])
    assert a[0, 1] == 0.0  # upright: the patch's vertical axis stays vertical
    np.testing.assert_allclose(laf[0, :, 2], [100.0, 80.0])


def _warp_and_compare(img: np.ndarray, a: np.ndarray, cfg: DescriptorConfig) -> tuple[float, float]:
    """Median distance of corresponding descriptors after warping by the 2x2 map ``a``, and median distance
    to a random other region."""
    h, w = img.shape
    centre = np.array([w / 2, h / 2])
    m = np.c_[a, centre - a @ centre]
    warped = cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR)
    reg = detect_regions(img)
    keep = np.linalg.norm(reg.center_px - centre, axis=1) < 150
    c0, s0 = reg.center_px[keep], reg.shape_px2[keep]
    c1 = c0 @ a.T + m[:, 2]
    s1 = a @ s0 @ a.T
    d = RegionDescriptor(cfg)
    d0, d1 = d.describe(img, c0, s0), d.describe(warped, c1, s1)
    same = np.linalg.norm(d0 - d1, axis=1)
    other = np.linalg.norm(d0 - np.roll(d1, 1, axis=0), axis=1)
    return float(np.median(same)), float(np.median(other))


def test_affine_invariance_of_upright_descriptor() -> None:
    # A horizontal stretch and shear keeps the vertical direction: the upright frame normalises it away.
    same, other = _warp_and_compare(textured(1), np.array([[1.4, 0.3], [0.0, 1.0]]), DescriptorConfig())
    assert same < 0.35
    assert other > 2.0 * same


def test_oriented_descriptor_handles_rotation() -> None:
    th = np.radians(40.0)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    same_up, _ = _warp_and_compare(textured(2), rot, DescriptorConfig(upright=True))
    same_or, other_or = _warp_and_compare(textured(2), rot, DescriptorConfig(upright=False))
    assert same_or < 0.45
    assert same_or < same_up
    assert other_or > 1.5 * same_or


def test_sift_histograms_equal_kornia_sift_descriptor() -> None:
    # The faster RootSIFT must give kornia's SIFTDescriptor output (float32 rounding only), on real patches,
    # on noise, and on flat patches (zero gradient everywhere).
    import torch
    from kornia.feature import SIFTDescriptor

    from vision_submaps.frontend.descriptors import SiftHistograms, affine_patches

    img = textured(3)
    reg = detect_regions(img)
    d = RegionDescriptor()
    rng = np.random.default_rng(0)
    for ps in (32, 41, 16):
        patches = np.concatenate(
            [
                affine_patches(img, d.lafs(reg.center_px, reg.shape_px2), ps),
                rng.integers(0, 256, (5, ps, ps), dtype=np.uint8),
                np.full((2, ps, ps), 77, np.uint8),
            ]
        )
        with torch.inference_mode():
            ref = SIFTDescriptor(ps, rootsift=True)(torch.from_numpy(patches).float().div(255.0)[:, None])
            ours = SiftHistograms(ps, torch.device("cpu"))(patches)
        assert ours.shape == (len(patches), 128)
        np.testing.assert_allclose(ours.numpy(), ref.numpy(), atol=1e-6, rtol=0)
