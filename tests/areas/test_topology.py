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


def _walk(topo: TopologicalMap, frames: range, start: list[float], step: list[float]) -> int:
    """Observe ``frames`` with the camera moving by ``step`` metres per frame from ``start``; the last frame."""
    for k, f in enumerate(frames):
        topo.observe(f, [], np.asarray(start) + k * np.asarray(step))
    return frames[-1]


def _door_world(back_y: float, back_step_x: float, drift_x: float = 0.0) -> TopologicalMap:
    """Room A (x < 3) left through a door at (3, 0) walking +x (frames 0-59, 5 cm per frame, map 1 entered at
    frame 30, decided at 40), a walk up and down the corridor (frames 60-159), then a crossing at
    (3 + drift_x, back_y) walking ``back_step_x`` per frame along x (frames 160-199, dated at frame 180)."""
    rng = np.random.default_rng(7)
    topo = TopologicalMap(TopologyConfig(), first_frame=0, landmark_ids=np.arange(50))
    _walk(topo, range(0, 60), [1.5, 0.0, 0.0], [0.05, 0.0, 0.0])  # at x = 3.0 on frame 30
    no = (np.zeros((0, 128), np.float32), np.zeros((0, 3)))
    topo.transition(40, np.arange(50), _desc(rng, 50), rng.uniform(0, 3, (50, 3)), np.arange(50, 60), *no,
                    np.eye(4), entered_frame=30)  # fmt: skip
    _walk(topo, range(60, 110), [4.5, 0.0, 0.0], [0.0, 0.08, 0.0])  # 4 m along the corridor and back
    _walk(topo, range(110, 160), [4.5, 4.0, 0.0], [0.0, -0.08 + back_y / 4.0 / 50, 0.0])
    x0 = 3.0 + drift_x - 20 * back_step_x
    _walk(topo, range(160, 200), [x0, back_y, 0.0], [back_step_x, 0.0, 0.0])  # at 3 + drift_x on frame 180
    return topo


def test_walking_back_through_the_door_reenters_the_room() -> None:
    """The crossing back through the door the room was left by re-enters the room's map; another door, the same
    door walked the same way, or a crossing farther away than odometry can drift are new areas."""
    rng = np.random.default_rng(8)

    def back(topo: TopologicalMap) -> str:
        no = (np.zeros((0, 128), np.float32), np.zeros((0, 3)))
        ev = topo.transition(190, np.arange(50, 60), _desc(rng, 10), rng.uniform(3, 6, (10, 3)),
                             np.arange(60, 70), *no, np.eye(4), entered_frame=180)  # fmt: skip
        return f"{ev.kind}:{ev.active_map_id}"

    # Back through the same door, walking -x, with 0.4 m of drift: room A again.
    topo = _door_world(back_y=0.0, back_step_x=-0.05, drift_x=0.4)
    match = topo.find_door_revisit(180)
    assert match is not None and match.map_id == 0 and match.door_frame == 30 and match.n_inliers == 0
    assert abs(match.rmse_m - 0.4) < 0.05
    assert back(topo) == "revisit:0" and topo.edges[-1].kind == "revisit" and len(topo.maps) == 2
    # Another door 2.5 m along the same wall: 2.5 m > 1 m + 10 % of the 13 m walked since: a new area.
    assert back(_door_world(back_y=2.5, back_step_x=-0.05)) == "new:2"
    # The same place crossed the same way (+x): not back through the door.
    assert back(_door_world(back_y=0.0, back_step_x=0.05)) == "new:2"
    # Without the camera path (no positions observed) there is no door evidence.
    assert TopologicalMap().find_door_revisit(10) is None
