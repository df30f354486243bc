"""Topological map: new maps, edges, descriptor + RANSAC revisit recognition."""

from __future__ import annotations

import numpy as np

from vision_submaps.areas.config import TopologyConfig
from vision_submaps.areas.topology import TopologicalMap, ransac_rigid, ratio_matches
from vision_submaps.core.geometry import se3, so3_exp


def _desc(rng: np.random.Generator, n: int) -> np.ndarray:
    d = np.abs(rng.normal(size=(n, 128)))
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)


def _noisy(rng: np.random.Generator, d: np.ndarray, s: float = 0.05) -> np.ndarray:
    e = np.abs(d + rng.normal(0, s / np.sqrt(128), d.shape))
    return (e / np.linalg.norm(e, axis=1, keepdims=True)).astype(np.float32)


def test_ransac_rigid_recovers_transform_with_outliers() -> None:
    rng = np.random.default_rng(0)
    src = rng.uniform(-3, 3, (60, 3))
    T = se3(so3_exp([0.1, -0.2, 0.3]), [0.5, -1.0, 0.2])
    dst = src @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 0.01, src.shape)
    dst[:15] += rng.uniform(-2, 2, (15, 3))
    T_est, inl = ransac_rigid(src, dst, 0.05, 200, 0)
    assert np.abs(T_est - T).max() < 0.02
    assert inl[15:].all() and inl[:15].sum() <= 1


def test_ratio_matches_finds_true_pairs() -> None:
    rng = np.random.default_rng(1)
    train = _desc(rng, 200)
    q = _noisy(rng, train[50:80])
    qi, ti = ratio_matches(q, train, 0.8)
    assert qi.size == 30 and np.array_equal(ti, np.arange(50, 80))


def test_revisit_reenters_closed_map_and_new_area_creates_one() -> None:
    rng = np.random.default_rng(2)
    ids_a = np.arange(100, 160, dtype=np.int64)
    desc_a, pts_a = _desc(rng, 60), rng.uniform(0, 5, (60, 3))
    ids_b = np.arange(500, 540, dtype=np.int64)
    desc_b, pts_b = _desc(rng, 40), rng.uniform(6, 12, (40, 3))
    topo = TopologicalMap(TopologyConfig(), first_frame=0, landmark_ids=ids_a)
    T1 = se3(np.eye(3), [6.0, 0.0, 0.0])
    # Leaving area A for B: B's descriptors match nothing stored -> new map 1.
    ev = topo.transition(50, ids_a, desc_a, pts_a, ids_b, _noisy(rng, desc_b[:20]), pts_b[:20], T1)
    assert ev.kind == "new" and ev.active_map_id == 1 and topo.active.id == 1
    assert topo.edges[0].to_id == 1 and np.allclose(topo.edges[0].T_from_to, T1)
    # Coming back into A with 5 cm of drift (a shifted world estimate): recognised, no third map.
    drift = se3(so3_exp([0, 0, 0.02]), [0.05, -0.03, 0.0])
    seen = np.arange(10, 40)
    pts_now = pts_a[seen] @ drift[:3, :3].T + drift[:3, 3]
    new_ids = np.arange(900, 920, dtype=np.int64)
    ev2 = topo.transition(120, ids_b, desc_b, pts_b, new_ids, _noisy(rng, desc_a[seen]), pts_now, np.eye(4))
    assert ev2.kind == "revisit" and ev2.active_map_id == 0 and len(topo.maps) == 2
    assert ev2.revisit is not None and ev2.revisit.n_inliers >= 25
    assert np.abs(ev2.revisit.T_stored_now - np.linalg.inv(drift)).max() < 1e-6
    assert np.isin(new_ids, topo.active.landmark_ids).all()
    d = topo.to_dict()
    assert d["active_map"] == 0 and [e["kind"] for e in d["edges"]] == ["new", "revisit"]


def test_inconsistent_geometry_is_not_a_revisit() -> None:
    rng = np.random.default_rng(3)
    ids_a = np.arange(60, dtype=np.int64)
    desc_a, pts_a = _desc(rng, 60), rng.uniform(0, 5, (60, 3))
    topo = TopologicalMap()
    topo.transition(
        10, ids_a, desc_a, pts_a, np.arange(100, 110), _desc(rng, 5), rng.uniform(size=(5, 3)), np.eye(4)
    )
    # Same descriptors but scrambled 3D positions: the rigid fit has no support.
    match = topo.find_revisit(_noisy(rng, desc_a[:30]), rng.permutation(pts_a[:30]))
    assert match is None


def test_a_recognition_that_moves_the_camera_farther_than_drift_is_refused() -> None:
    """The same landmarks seen again after 10 m of travel: a fit that moves the camera 0.3 m is a revisit, one
    that moves it 5 m (a look-alike place elsewhere) is not (bound 1 m + 10 % of the 10 m)."""
    rng = np.random.default_rng(3)
    ids_a = np.arange(100, 160, dtype=np.int64)
    desc_a, pts_a = _desc(rng, 60), rng.uniform(0, 5, (60, 3))
    ids_b = np.arange(500, 540, dtype=np.int64)
    desc_b, pts_b = _desc(rng, 40), rng.uniform(6, 12, (40, 3))
    seen = np.arange(10, 40)
    # max_shift_m = 0 switches the test off: the 5 m fit is then taken as a revisit.
    for shift_m, revisit, cfg in ((0.3, True, TopologyConfig()), (5.0, False, TopologyConfig()),
                                  (5.0, True, TopologyConfig(max_shift_m=0.0))):  # fmt: skip
        topo = TopologicalMap(cfg, first_frame=0, landmark_ids=ids_a)
        for f in range(0, 51, 10):
            topo.observe(f, [], [0.0, 0.0, 0.0])
        topo.transition(50, ids_a, desc_a, pts_a, ids_b, _noisy(rng, desc_b[:20]), pts_b[:20], np.eye(4))
        for k, f in enumerate(range(60, 101, 10)):  # 5 m along x, then 5 m back to the start
            topo.observe(f, [], [1.0 * (k + 1), 0.0, 0.0])
        topo.observe(110, [], [0.0, 0.0, 0.0])
        # The current world estimate of A's landmarks is off by shift_m (drift, or a look-alike place).
        pts_now = pts_a[seen] + [shift_m, 0.0, 0.0]
        ev = topo.transition(
            120, ids_b, desc_b, pts_b, np.arange(900, 910), _noisy(rng, desc_a[seen]), pts_now, np.eye(4)
        )
        assert (ev.kind == "revisit") is revisit
    assert (
        TopologicalMap(TopologyConfig(max_shift_m=0.0)).find_revisit(
            np.zeros((0, 128), np.float32), np.zeros((0, 3))
        )
        is None
    )
