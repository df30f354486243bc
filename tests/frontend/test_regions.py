"""Region detection: recovery of drawn ellipses, nested MSER chains, the suppression options, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision_submaps.core.errors import ConfigError, InputError
from vision_submaps.frontend.regions import RegionConfig, detect_regions, plain_mser_regions


def drawn_ellipses(seed: int = 0, n: int = 12):
    """A 480x640 image of well-separated filled ellipses with known centre, axes and angle."""
    rng = np.random.default_rng(seed)
    img = np.full((480, 640), 128, np.uint8)
    truth = []
    for k in range(n):
        cx, cy = 80 + (k % 4) * 160, 80 + (k // 4) * 160
        a, b = rng.uniform(18, 40), rng.uniform(8, 17)
        ang = rng.uniform(-80, 80)
        grey = 30 if k % 2 else 230
        # Sub-pixel drawing (shift=4) so that the true centre is not on the pixel grid.
        c = (cx + rng.uniform(-0.5, 0.5), cy + rng.uniform(-0.5, 0.5))
        cv2.ellipse(img, (round(c[0] * 16), round(c[1] * 16)), (round(a * 16), round(b * 16)), ang, 0, 360, grey,
                    -1, cv2.LINE_AA, shift=4)  # fmt: skip
        truth.append((c[0], c[1], a, b, ang))
    return img, np.asarray(truth)


def test_drawn_ellipses_are_recovered() -> None:
    img, truth = drawn_ellipses()
    reg = detect_regions(img)
    axes, ang = reg.axes_px, reg.angle_deg
    signs = []
    for cx, cy, a, b, th in truth:
        k = int(np.argmin(np.linalg.norm(reg.center_px - [cx, cy], axis=1)))
        signs.append(np.sign(reg.contrast[k]))
        assert np.linalg.norm(reg.center_px[k] - [cx, cy]) < 0.3  # cv2.ellipse draws a polygon
        # The anti-aliased rim is one pixel wide; the highest-contrast member of the nest hugs the edge.
        assert abs(axes[k, 0] - a) < 0.6
        assert abs(axes[k, 1] - b) < 0.6
        assert abs(((ang[k] - th) + 90) % 180 - 90) < 2.0
    # One region per ellipse: the nested MSER chain of each blob is suppressed to one member.
    assert len(reg) == len(truth)
    inside_grey = img[np.round(truth[:, 1]).astype(int), np.round(truth[:, 0]).astype(int)]
    np.testing.assert_array_equal(signs, np.where(inside_grey > 128, 1, -1))


def test_plain_mser_keeps_nested_duplicates() -> None:
    img, truth = drawn_ellipses()
    assert len(plain_mser_regions(img)) > len(truth)


def test_flat_black_and_bad_images() -> None:
    assert len(detect_regions(np.zeros((100, 120), np.uint8))) == 0
    assert len(detect_regions(np.full((100, 120), 77, np.uint8))) == 0
    with pytest.raises(InputError, match="shape"):
        detect_regions(np.zeros((100,), np.uint8))
    with pytest.raises(InputError):
        detect_regions(np.zeros((4, 4), np.uint8))


def test_other_image_types_match_uint8() -> None:
    img, _ = drawn_ellipses()
    ref = detect_regions(img)
    for other in (
        img.astype(np.float32) / 255.0,
        img.astype(np.uint16) * 257,
        cv2.cvtColor(img, cv2.COLOR_GRAY2BGR),
    ):
        np.testing.assert_allclose(detect_regions(other).center_px, ref.center_px)


def test_graph_detector_finds_the_ellipses() -> None:
    img, truth = drawn_ellipses()
    reg = detect_regions(img, RegionConfig(detector="graph"))
    for cx, cy, *_ in truth:
        assert np.min(np.linalg.norm(reg.center_px - [cx, cy], axis=1)) < 1.0


def test_config_validation() -> None:
    with pytest.raises(ConfigError):
        RegionConfig(detector="sift")
    with pytest.raises(ConfigError):
        RegionConfig(nms_iou=0.0)
    with pytest.raises(ConfigError):
        RegionConfig(nms_keep="random")


def test_moments_of_nested_point_lists_equal_direct_sums() -> None:
    # Nested MSER point lists share their prefixes; the moments must equal those of each list on its own.
    from vision_submaps.frontend.regions import _chained_tails, _moments_from_point_lists

    img, _ = drawn_ellipses(3)
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(np.clip(img + rng.normal(0, 12, img.shape), 0, 255).astype(np.uint8), (5, 5), 2.0)
    regions, _ = cv2.MSER_create(delta=3, max_variation=0.5).detectRegions(img)
    regions = list(regions) + [regions[0][:5], regions[0][:5][::-1]]  # a repeated prefix, then not a prefix
    assert len(regions) > 50
    lens = np.array([len(r) for r in regions], dtype=np.int64)
    assert _chained_tails(regions, lens).sum() > 20  # the shared-prefix path is exercised
    assert not _chained_tails(regions, lens)[-1]
    center, shape, area, mean_grey = _moments_from_point_lists(regions, img)
    for k, r in enumerate(regions):
        p = r.reshape(-1, 2).astype(np.float64)
        assert area[k] == len(p)
        np.testing.assert_allclose(center[k], p.mean(axis=0), rtol=0, atol=1e-9)
        cov = np.cov(p.T, bias=True) + np.eye(2) / 12.0
        np.testing.assert_allclose(shape[k], 4.0 * cov, rtol=0, atol=1e-6)
        assert mean_grey[k] == pytest.approx(img[r[:, 1], r[:, 0]].mean(), abs=1e-9)


def staircase_blobs(seed: int = 0):
    """A 480x640 image of six two-level blobs: a bright disc of radius 12 on a plateau disc of radius 30."""
    rng = np.random.default_rng(seed)
    img = np.full((480, 640), 60.0)
    centres = np.array([(160 + 160 * (k % 3), 140 + 200 * (k // 3)) for k in range(6)], dtype=np.float64)
    for cx, cy in centres.astype(int):
        cv2.circle(img, (cx * 16, cy * 16), 30 * 16, 130.0, -1, cv2.LINE_AA, shift=4)
        cv2.circle(img, (cx * 16, cy * 16), 12 * 16, 200.0, -1, cv2.LINE_AA, shift=4)
    img = cv2.GaussianBlur(img, (0, 0), 1.5) + rng.normal(0.0, 2.0, img.shape)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8), centres


def test_persistence_suppression_keeps_both_levels_of_each_blob() -> None:
    img, centres = staircase_blobs()
    counts = {}
    for method in ("contrast", "persistence"):
        reg = detect_regions(img, RegionConfig(nms_keep=method))
        radius = np.sqrt(np.prod(reg.axes_px, axis=1))
        owner = np.argmin(np.linalg.norm(reg.center_px[:, None] - centres[None], axis=2), axis=1)
        assert np.all(np.linalg.norm(reg.center_px - centres[owner], axis=1) < 0.5)
        outer, inner = np.abs(radius - 30.0) < 1.0, np.abs(radius - 12.0) < 2.0
        assert np.all(outer | inner)
        # Both nest levels (area ratio 6) of every blob survive; the plateau is kept once per blob.
        np.testing.assert_array_equal(np.bincount(owner[outer], minlength=6), np.ones(6))
        assert np.all(np.bincount(owner[inner], minlength=6) >= 1)
        counts[method] = int(inner.sum())
    # Contrast-first suppression keeps 13 members of the six inner nests (the highest-contrast member hugs the
    # inside of the blurred edge and a second one survives outside it); the most persistent member, which most
    # of the nest agrees with, suppresses more of its nest: 9.
    assert counts == {"contrast": 13, "persistence": 9}


def test_default_suppression_unchanged_by_the_persistence_option() -> None:
    img, _ = drawn_ellipses()
    a = detect_regions(img, RegionConfig())
    b = detect_regions(img, RegionConfig(nest_iou=0.5))
    np.testing.assert_array_equal(a.center_px, b.center_px)
    np.testing.assert_array_equal(a.shape_px2, b.shape_px2)
    with pytest.raises(ConfigError):
        RegionConfig(nms_keep="stable")
    with pytest.raises(ConfigError):
        RegionConfig(nest_iou=1.0)


def _drawn_ellipses(major: tuple[float, float], minor: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """48 anti-aliased ellipses, dark and bright in turn, on a grey 640x480 image: the image and the (48, 2) true
    centres (sub-pixel); semi-axes drawn uniformly from ``major`` and ``minor``, pixels."""
    rng = np.random.default_rng(3)
    img = np.full((480, 640), 128, np.uint8)
    truth = []
    for k in range(48):
        a, b = rng.uniform(*major), rng.uniform(*minor)
        ang, grey = rng.uniform(-80, 80), 40 if k % 2 else 216
        c = (40 + (k % 8) * 80 + rng.uniform(-0.5, 0.5), 40 + (k // 8) * 80 + rng.uniform(-0.5, 0.5))
        cv2.ellipse(img, (round(c[0] * 16), round(c[1] * 16)), (round(a * 16), round(b * 16)), ang, 0, 360, grey,
                    -1, cv2.LINE_AA, shift=4)  # fmt: skip
        truth.append(c)
    return img, np.asarray(truth)


def test_upsampled_mser_measures_small_regions_between_pixels() -> None:
    """MSER on the 2x resized image: the centres of small drawn ellipses (semi-axes 2.5-7 px, sub-pixel centres)
    are found about twice as accurately, with no offset from the resize (a wrong pixel-centre convention would
    shift every centre by 0.25 px)."""
    img, centres = _drawn_ellipses(major=(4.0, 7.0), minor=(2.5, 4.0))
    offsets = {}
    for up in (1.0, 2.0):
        reg = detect_regions(img, RegionConfig(mser_upsample=up, min_area_px=10))
        nearest = np.argmin(np.linalg.norm(reg.center_px[None] - centres[:, None], axis=2), axis=1)
        offsets[up] = reg.center_px[nearest] - centres
    err1, err2 = (np.linalg.norm(offsets[u], axis=1) for u in (1.0, 2.0))
    assert err2.mean() < 0.05 and err2.max() < 0.12
    assert err2.mean() < 0.6 * err1.mean()
    assert np.all(np.abs(offsets[2.0].mean(axis=0)) < 0.03)
    with pytest.raises(ConfigError, match="mser_upsample"):
        RegionConfig(mser_upsample=0.25)


def test_half_size_mser_maps_its_regions_back_without_offset() -> None:
    """MSER on the image at half size (``mser_upsample=0.5``, the fast setting): every drawn ellipse (semi-axes
    5-14 px) is found, its centre mapped back to the full image's pixels with no offset from the resize, at about
    twice the centre error of the full-size detection (when written: 0.133 against 0.069 px mean)."""
    img, centres = _drawn_ellipses(major=(8.0, 14.0), minor=(5.0, 8.0))
    err = {}
    for scale in (1.0, 0.5):
        reg = detect_regions(img, RegionConfig(mser_upsample=scale))
        nearest = np.argmin(np.linalg.norm(reg.center_px[None] - centres[:, None], axis=2), axis=1)
        offsets = reg.center_px[nearest] - centres
        err[scale] = np.linalg.norm(offsets, axis=1)
        assert np.all(np.abs(offsets.mean(axis=0)) < 0.05)
    assert err[0.5].max() < 0.4 and err[0.5].mean() < 0.2
    assert err[0.5].mean() > 1.3 * err[1.0].mean()


def test_half_size_regions_measured_again_at_full_size() -> None:
    """``full_res_regions``: the regions MSER finds at half size, each grown again from its most extreme pixel
    in the full image to the region's grey level, are measured as precisely as the full-size detection's (when
    written: 0.069 / 0.064 px mean centre error against 0.069 / 0.075 at full size and 0.133 / 0.166 at half
    size, for semi-axes 5-14 and 2.5-7 px), with no offset and every drawn ellipse found."""
    for major, minor in (((8.0, 14.0), (5.0, 8.0)), ((4.0, 7.0), (2.5, 4.0))):
        img, centres = _drawn_ellipses(major=major, minor=minor)
        err, off = {}, {}
        for name, cfg in {
            "full": RegionConfig(min_area_px=10),
            "half": RegionConfig(min_area_px=10, mser_upsample=0.5),
            "remeasured": RegionConfig(min_area_px=10, mser_upsample=0.5, full_res_regions=True),
        }.items():
            reg = detect_regions(img, cfg)
            nearest = np.argmin(np.linalg.norm(reg.center_px[None] - centres[:, None], axis=2), axis=1)
            off[name] = reg.center_px[nearest] - centres
            err[name] = np.linalg.norm(off[name], axis=1)
        assert err["remeasured"].max() < 0.25
        assert err["remeasured"].mean() < 1.1 * err["full"].mean()
        assert err["remeasured"].mean() < 0.6 * err["half"].mean()
        assert np.all(np.abs(off["remeasured"].mean(axis=0)) < 0.03)
    # Without a reduced image the option would do nothing: a setting error instead.
    for cfg in ({"full_res_regions": True}, {"full_res_regions": True, "mser_upsample": 2.0}):
        with pytest.raises(
            ConfigError, match="full_res_regions .* needs detector 'mser' and mser_upsample < 1"
        ):
            RegionConfig(**cfg)
    with pytest.raises(ConfigError, match="full_res_regions"):
        RegionConfig(full_res_regions=True, mser_upsample=0.5, detector="graph")


def test_a_region_that_leaks_at_full_size_keeps_its_half_size_measurement() -> None:
    """A dark disc joined to a large dark block by a one-pixel line: at half size the line averages with its
    neighbours to mid grey and the disc is a region of its own; grown again at full size it would run along the
    line out of its window, so it keeps the half-size measurement instead of becoming the block (at full size
    MSER does not find the disc at all: its extremal region contains the block)."""
    img = np.full((240, 320), 128, np.uint8)
    cv2.circle(img, (80, 120), 12, 40, -1)
    img[120, 80:] = 40
    img[:, 260:] = 40
    assert len(detect_regions(img, RegionConfig())) == 0
    half = detect_regions(img, RegionConfig(mser_upsample=0.5))
    again = detect_regions(img, RegionConfig(mser_upsample=0.5, full_res_regions=True))
    assert len(half) == len(again) == 1
    np.testing.assert_allclose(again.center_px, [[80.0, 120.0]], atol=0.2)
    np.testing.assert_array_equal(again.center_px, half.center_px)
    np.testing.assert_array_equal(again.area_px, half.area_px)
