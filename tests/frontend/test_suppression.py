"""Nested suppression of overlapping ellipses and the persistence of nest members."""

from __future__ import annotations

import numpy as np

from vision_submaps.frontend.ellipses import ellipse_from_axes
from vision_submaps.frontend.suppression import nest_persistence, suppress_nested


def test_suppress_nested_keeps_one_per_nest() -> None:
    c = np.array([[50.0, 50.0], [50.2, 50.1], [50.0, 50.0], [120.0, 40.0]])
    s = ellipse_from_axes(np.array([10.0, 10.3, 20.0, 10.0]), np.array([6.0, 6.1, 12.0, 6.0]), np.zeros(4))
    kept = suppress_nested(c, s, np.array([1.0, 2.0, 3.0, 0.5]), iou_max=0.8)
    # 0 and 1 are near-identical (1 scores higher); 2 is a larger member of the nest, 3 is elsewhere.
    assert sorted(kept.tolist()) == [1, 2, 3]


def test_nest_persistence_counts_same_polarity_near_duplicates() -> None:
    # Three concentric circles of radius 20-21 (pairwise IoU >= 0.9), a radius-30 circle (IoU <= 0.49 with
    # them) and a dark radius-20.5 circle on the same centre: persistences 3, 3, 3, 1, 1.
    radii = np.array([20.0, 20.5, 21.0, 30.0, 20.5])
    center = np.tile([100.0, 100.0], (5, 1))
    shape = ellipse_from_axes(radii, radii, np.zeros(5))
    polarity = np.array([1, 1, 1, 1, -1], dtype=np.int8)
    np.testing.assert_array_equal(nest_persistence(center, shape, polarity, 0.8), [3, 3, 3, 1, 1])
