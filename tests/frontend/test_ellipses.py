"""Ellipse geometry: semi-axes and angle round trip, sampled IoU against a rasterised overlap, disk samples."""

from __future__ import annotations

import numpy as np

from vision_submaps.frontend.ellipses import ellipse_axes, ellipse_from_axes, ellipse_iou, unit_disk_samples


def test_axes_roundtrip() -> None:
    rng = np.random.default_rng(1)
    major, minor = rng.uniform(5, 30, 40), rng.uniform(1, 5, 40)
    angle = rng.uniform(-89.9, 90, 40)
    axes, ang = ellipse_axes(ellipse_from_axes(major, minor, angle))
    np.testing.assert_allclose(axes[:, 0], major, rtol=1e-12)
    np.testing.assert_allclose(axes[:, 1], minor, rtol=1e-12)
    np.testing.assert_allclose(ang, angle, atol=1e-9)


def test_ellipse_iou_matches_rasterised_overlap() -> None:
    rng = np.random.default_rng(2)
    yy, xx = np.mgrid[0:120:0.15, 0:120:0.15]
    for _ in range(5):
        c = rng.uniform(50, 70, (2, 2))
        s = ellipse_from_axes(rng.uniform(10, 25, 2), rng.uniform(5, 10, 2), rng.uniform(-90, 90, 2))
        masks = []
        for k in range(2):
            d = np.stack([xx - c[k, 0], yy - c[k, 1]], axis=-1)
            masks.append(np.einsum("...i,ij,...j", d, np.linalg.inv(s[k]), d) <= 1.0)
        truth = (masks[0] & masks[1]).sum() / (masks[0] | masks[1]).sum()
        est = ellipse_iou(c[:1], s[:1], c[1:], s[1:], 400)[0]
        assert abs(est - truth) < 0.02
    same = ellipse_iou(c[:1], s[:1], c[:1], s[:1])
    np.testing.assert_allclose(same, 1.0)


def test_unit_disk_samples_are_uniform() -> None:
    u = unit_disk_samples(1000)
    r = np.linalg.norm(u, axis=1)
    assert r.max() <= 1.0
    assert abs(np.mean(r <= np.sqrt(0.5)) - 0.5) < 0.01  # half of the area lies inside radius 1/sqrt(2)
