"""The geometric evidence of the persistent detector: separating plane, far boundary, view region, passage."""

from __future__ import annotations

import numpy as np

from vision_submaps.areas.evidence import far_boundary, mostly_in, passage, separating_plane


def test_separating_plane_follows_an_elongated_cluster() -> None:
    # A 12 x 2 m corridor (y in [1.5, 3.5]) with a 5 x 5 m room north of its east end (y in [3.5, 8.5]):
    # the medians' difference is diagonal and cuts through both; Fisher's direction is the wall normal (y).
    rng = np.random.default_rng(0)
    corridor = np.column_stack(
        [rng.uniform(6, 18, 300), rng.uniform(1.55, 3.45, 300), rng.uniform(0.3, 2.2, 300)]
    )
    room = np.column_stack(
        [rng.uniform(12, 17, 200), rng.uniform(3.55, 8.5, 200), rng.uniform(0.3, 2.2, 200)]
    )
    plane = separating_plane(corridor, room)
    assert plane is not None
    normal, offset, overlap = plane
    assert overlap <= 0.01
    assert abs(normal[1]) > 0.98
    # Along the median difference alone the clusters interleave: some corridor landmarks project beyond
    # some room landmarks, so no threshold separates them.
    d = np.median(room, axis=0) - np.median(corridor, axis=0)
    d /= np.linalg.norm(d)
    assert float(np.max(corridor @ d)) > float(np.min(room @ d)) + 1.0


def test_far_boundary_ignores_far_points_beyond_a_gap() -> None:
    rng = np.random.default_rng(3)
    bulk = rng.uniform(-4.0, 0.0, 60)  # a room's landmarks along the motion, ending at its wall (0 m)
    far = np.array(
        [2.4, 3.1, 4.2, 5.0, 6.0]
    )  # the corridor's end seen through the door, put in the room's cluster
    s = np.concatenate([bulk, far])
    b = far_boundary(s, 0.95, 1.0)
    assert float(np.quantile(bulk, 0.95)) - 1e-9 <= b <= 0.0
    assert far_boundary(s, 0.95, np.inf) > 2.0  # without the gap test the far points set the boundary


def test_mostly_in_matches_the_per_frame_definition() -> None:
    rng = np.random.default_rng(11)
    groups = [rng.choice(400, rng.integers(0, 30), replace=False).astype(np.int64) for _ in range(500)]
    groups[3] = np.zeros(0, dtype=np.int64)
    ids = rng.choice(400, 150, replace=False).astype(np.int64)
    expected = np.array([g.size > 0 and np.isin(g, ids).mean() > 0.5 for g in groups])
    got = mostly_in(groups, ids)
    assert got.dtype == bool and got.shape == (500,)
    assert 50 < int(expected.sum()) < 450  # both outcomes occur
    np.testing.assert_array_equal(got, expected)
    # Exactly half is not "mostly"; no groups and only empty groups give all False.
    np.testing.assert_array_equal(
        mostly_in([np.array([1, 2]), np.array([1, 9, 2])], np.array([1, 2])), [True, True]
    )
    np.testing.assert_array_equal(mostly_in([np.array([1, 5])], np.array([1])), [False])
    assert mostly_in([], ids).shape == (0,)
    np.testing.assert_array_equal(mostly_in([np.zeros(0, dtype=np.int64)] * 2, ids), [False, False])


def test_the_passage_through_a_point_spans_a_step_on_either_side() -> None:
    fine = np.column_stack([np.arange(0.0, 3.0, 0.05), np.zeros(60)])
    fine_m = fine[:, 0] - fine[0, 0]  # a straight track: metres travelled = x
    np.testing.assert_allclose(passage(fine, fine_m, 30, 1.0), [1.0, 0.0], atol=1e-9)  # 0.5 m either side
    coarse = np.column_stack([np.arange(0.0, 4.8, 0.6), np.zeros(8)])  # steps longer than half the length
    coarse_m = coarse[:, 0]
    np.testing.assert_allclose(passage(coarse, coarse_m, 4, 1.0), [1.2, 0.0], atol=1e-9)
    np.testing.assert_allclose(passage(coarse, coarse_m, 0, 1.0), [0.6, 0.0], atol=1e-9)  # the track's ends
    np.testing.assert_allclose(passage(coarse, coarse_m, 7, 1.0), [0.6, 0.0], atol=1e-9)
