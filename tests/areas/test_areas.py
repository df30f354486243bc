"""New-area detection on seeded covisibility streams (perfect data association)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from vision_submaps.areas.detector import AreaConfig, make_area_detector, separating_plane
from vision_submaps.areas.topology import TopologicalMap
from vision_submaps.core.errors import ConfigError
from vision_submaps.synthetic.streams import Stream, make_stream


def _run(case: str, detector: str) -> tuple[list[int], Stream]:
    s = make_stream(case, seed=0)
    det = make_area_detector(AreaConfig(detector=detector))
    splits = [f for f in range(len(s)) if det.update(**s.frame_inputs(f)).split]
    return splits, s


def _candidate(points_old: np.ndarray, points_new: np.ndarray, frame: int = 0) -> Any:
    """A level-0 candidate whose cut passes Eq. (8), with old landmarks 0.. and new ones after them."""
    from vision_submaps.areas.detector import Candidate

    n_old, n_new = len(points_old), len(points_new)
    return Candidate(
        frame=frame,
        bisection=None,  # type: ignore[arg-type]
        sim=None,  # type: ignore[arg-type]
        new_side=1,
        view_fraction_new=1.0,
        new_ids=np.arange(n_old, n_old + n_new),
        closed_ids=np.arange(n_old),
        points_old=points_old,
        points_new=points_new,
        ncut=0.1,
        lambda2=0.05,
        level=0,
    )


def test_config_rejects_unknown_keys_and_detectors() -> None:
    with pytest.raises(ConfigError, match="bogus"):
        AreaConfig.from_dict({"bogus": 1})
    with pytest.raises(ConfigError):
        AreaConfig(detector="nope")
    assert AreaConfig.from_dict({"ncut_max": 0.2, "spectral": {"seed": 3}}).spectral.seed == 3


def test_static_camera_never_splits() -> None:
    for det in ("paper", "default"):
        splits, _ = _run("static", det)
        assert splits == []


@pytest.mark.slow
def test_default_detector_never_splits_in_single_room() -> None:
    splits, _ = _run("single_room", "default")
    assert splits == []


@pytest.mark.slow
def test_default_detector_splits_after_the_doorway() -> None:
    splits, s = _run("room_corridor", "default")
    t = s.transitions[0][0]
    assert splits, "no split detected"
    first = splits[0]
    travelled = s.travelled_m[first] - s.travelled_m[t]
    # At the passage: within 1 m of travel of the doorway crossing (measured: -0.70 m, seed 0; on these
    # idealised streams the room's door wall falls into the corridor's cluster, so the room's boundary
    # along the path lies before the door).
    assert abs(travelled) <= 1.0


@pytest.mark.slow
def test_loop_re_enters_the_first_local_map() -> None:
    # The pipeline's use of the detector and the topological map, with per-frame noisy descriptors.
    s = make_stream("loop", seed=0)
    det = make_area_detector(AreaConfig())
    topo = TopologicalMap()
    kinds = []
    for f in range(len(s)):
        inp = s.frame_inputs(f)
        topo.observe(f, inp["matched_ids"])
        d = det.update(**inp)
        if not d.split:
            continue
        closed = d.closed_map_ids
        now = inp["matched_ids"]
        ev = topo.transition(
            f,
            closed,
            s.observe_descriptors(f, closed),
            s.landmark_points[s.index_of(closed)],
            d.new_map_ids,
            s.observe_descriptors(f, now),
            s.landmark_points[s.index_of(now)],
            np.eye(4),
        )
        kinds.append((f, ev.kind, ev.active_map_id))
        if ev.kind == "revisit":
            det.restart(f, topo.active.landmark_ids)
    back = s.transitions[-1][0]  # corridor -> room A
    reentries = [(f, m) for f, k, m in kinds if k == "revisit"]
    assert reentries, f"no re-entry: {kinds}"
    f, m = reentries[-1]
    assert m == 0
    assert abs(s.travelled_m[f] - s.travelled_m[back]) <= 1.0
    assert topo.active.id == 0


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


def test_doorway_evidence_dates_the_entry() -> None:
    # Free widths from exact range scans of the floor plan; the default needs the landmark boundary crossing
    # and a doorway, and dates the entry at the doorway. (The whole two-door walk: the slow test below.)
    s = make_stream("room_corridor", seed=0, density_per_m=3.0)
    entries = _doorway_run(s, stop=s.transitions[0][0] + 80)
    assert len(entries) == 1
    # Measured: -0.04 m of travel from the first frame inside the corridor.
    assert abs(float(s.travelled_m[entries[0]] - s.travelled_m[s.transitions[0][0]])) <= 0.3


def _doorway_run(s: Stream, stop: int | None = None) -> list[int]:
    from vision_submaps.areas.freespace import FreeSpace

    fs = FreeSpace()
    det = make_area_detector(AreaConfig())
    entries = []
    for f in range(len(s) if stop is None else min(stop, len(s))):
        T = s.T_world_cam(f)
        w = fs.update(s.range_scan(f) if f % 2 == 0 else None, T, T[:3, 1])  # integrated every 2nd frame
        d = det.update(**s.frame_inputs(f), cam_down_world=T[:3, 1], free_width_m=w)
        if d.split:
            entries.append(d.entered_frame)
    return entries


@pytest.mark.slow
def test_doorway_evidence_dates_both_entries() -> None:
    s = make_stream("room_corridor_room", seed=0)
    entries = _doorway_run(s)
    true = [t for t, _, _ in s.transitions]
    assert len(entries) == len(true) == 2
    # Measured: -0.04 and -0.08 m of travel from the first frame inside the new area.
    for e, t in zip(entries, true, strict=True):
        assert abs(float(s.travelled_m[e] - s.travelled_m[t])) <= 0.3


def test_candidates_with_isolated_nodes() -> None:
    # An isolated node (label -1) used to make the level-0 view-side count fail on mismatched shapes.
    rng = np.random.default_rng(3)
    ids = rng.choice(1 << 40, 81, replace=False).astype(np.int64)
    pts = np.column_stack([np.linspace(0, 8, 81), np.zeros(81), np.ones(81)])
    # The doorway test keeps this straight walk along a way of constant width (no doorway) from splitting,
    # so node 80 stays in the graph.
    det = make_area_detector(AreaConfig(min_graph_nodes=20))
    det.update(0, ids[80:], ids, pts, np.zeros(3), free_width_m=2.0)  # node 80: seen alone, zero degree
    for f in range(1, 60):
        c = min(75, f)
        d = det.update(
            f, ids[max(0, c - 10) : c + 5], ids, pts, np.array([0.1 * f, 0.0, 1.0]), free_width_m=2.0
        )
        assert d.n_nodes >= 1
    assert int(np.sum(det.graph.similarity().last_seen == 0)) == 1


@pytest.mark.slow
def test_paper_detector_splits_inside_the_room() -> None:
    # Documents the paper rule's known failure with perfect association: splits before the doorway.
    splits, s = _run("room_corridor", "paper")
    assert any(f < s.transitions[0][0] for f in splits)


def test_decision_fields_and_restart() -> None:
    s = make_stream("room_corridor", seed=1)
    det = make_area_detector(AreaConfig(detector="paper"))
    for f in range(len(s)):
        d = det.update(**s.frame_inputs(f))
        if d.split:
            assert d.new_map_ids.size >= 10 and d.closed_map_ids.size >= 10
            assert np.intersect1d(d.new_map_ids, d.closed_map_ids).size == 0
            assert np.isfinite(d.ncut) and d.ncut <= 0.3 and d.lambda2 <= 0.25
            assert set(det.graph.node_ids().tolist()) <= set(d.new_map_ids.tolist())
            break
    else:
        pytest.fail("paper detector never split")


def test_far_boundary_ignores_far_points_beyond_a_gap() -> None:
    from vision_submaps.areas.detector import far_boundary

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
    from vision_submaps.areas.detector import mostly_in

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


def test_geometric_tests_work_on_the_floor_plan_when_the_vertical_is_known() -> None:
    from vision_submaps.areas.detector import PersistentAreaDetector

    rng = np.random.default_rng(5)
    xz = rng.uniform(-3.0, 3.0, (40, 2))
    high = np.column_stack([xz[:20, 0], np.full(20, -1.8), xz[:20, 1]])  # camera frame: y down
    low = np.column_stack([xz[20:, 0], np.full(20, -0.2), xz[20:, 1]])
    cand = _candidate(high, low, frame=0)
    det = PersistentAreaDetector(AreaConfig(min_cluster_size=10))
    # Without a vertical the high and low landmarks are cleanly separated by a horizontal plane ...
    assert det._graph_evidence(cand, np.zeros(0)) == ""
    ids = np.arange(40)
    det.update(0, ids, ids, np.vstack([high, low]), np.zeros(3), cam_down_world=np.array([0.0, 1.0, 0.0]))
    # ... which is no area boundary: on the floor plan the two groups overlap.
    assert det._graph_evidence(cand, np.zeros(0)) == "not_separated"


def test_split_dates_the_entry_before_the_decision() -> None:
    s = make_stream("room_corridor", seed=0)
    det = make_area_detector(AreaConfig())
    decisions = [d for d in (det.update(**s.frame_inputs(f)) for f in range(len(s))) if d.split]
    assert decisions, "no split on the room -> corridor stream"
    d = decisions[0]
    # The decision waits for the evidence to persist; the entry is dated at the crossing, earlier.
    assert d.entered_frame < d.frame
    assert d.frame - d.entered_frame >= AreaConfig().persist_runs - 1


def test_a_cluster_beside_the_path_is_not_left_by_walking_past_it() -> None:
    from dataclasses import replace as dc_replace

    from vision_submaps.areas.detector import PersistentAreaDetector

    rng = np.random.default_rng(11)
    # Camera frame of the first pose (x right, y down, z forward): the camera walks 3 m along +x at 1.2 m
    # height; one wall's landmarks lie beside the path (z = +3 m), the others ahead and across (z = -1 m).
    beside = np.column_stack([rng.uniform(-1.0, 2.0, 30), rng.uniform(-1.0, 0.5, 30), np.full(30, 3.0)])
    ahead = np.column_stack([rng.uniform(2.0, 8.0, 30), rng.uniform(-1.0, 0.5, 30), np.full(30, -1.0)])
    cand = _candidate(beside, ahead, frame=30)
    cfg = AreaConfig(min_cluster_size=10)
    for config, expected in ((cfg, True), (dc_replace(cfg, motion_alignment_min=0.0), False)):
        det = PersistentAreaDetector(config)
        pts, ids = np.vstack([beside, ahead]), np.arange(60)
        for f in range(31):
            cam = np.array([-1.5 + 0.15 * f, 0.0, 0.0])
            det.update(
                f, ids[:30] if f < 15 else ids[30:], ids, pts, cam, cam_down_world=np.array([0.0, 1.0, 0.0])
            )
        reason = det._position_evidence(cand, cam)
        # The cut runs along the path (separating normal across it): walking past the wall is not leaving.
        assert (reason == "not_moving_into_new") == expected, reason


def test_a_turn_right_after_the_door_still_crosses_through_the_doorway() -> None:
    """The camera walks 3 m along +x through a 1 m doorway at x = 0, then turns to +z: measured along its last
    metre of travel it walks beside the cut; measured along its path through the doorway it has left the room."""
    from dataclasses import replace as dc_replace

    from vision_submaps.areas.detector import PersistentAreaDetector

    rng = np.random.default_rng(12)
    # Floor plan x, z (camera frame of the first pose, y down): the room behind the door, the next one beyond.
    room = np.column_stack(
        [rng.uniform(-4.0, -0.3, 40), rng.uniform(-1.0, 0.5, 40), rng.uniform(-2.0, 2.0, 40)]
    )
    beyond = np.column_stack(
        [rng.uniform(0.4, 4.0, 40), rng.uniform(-1.0, 0.5, 40), rng.uniform(-2.0, 3.0, 40)]
    )
    cand = _candidate(room, beyond, frame=52)
    pts, ids = np.vstack([room, beyond]), np.arange(80)
    path = [np.array([-3.0 + 0.1 * f, 0.0, 0.0]) for f in range(39)]  # to x = 0.8 m
    path += [np.array([0.8, 0.0, 0.1 * k]) for k in range(1, 15)]  # then 1.4 m along +z
    cfg = AreaConfig(min_cluster_size=10, persist_runs=10_000, crossing_runs=10_000)  # never splits by itself
    reasons = {}
    for direction in ("motion", "doorway"):
        det = PersistentAreaDetector(dc_replace(cfg, crossing_direction=direction))
        for f, cam in enumerate(path):
            width = 1.0 if abs(cam[0]) < 0.15 and cam[2] == 0.0 else 2.5  # the doorway's narrow free width
            det.update(
                f, ids[:40] if cam[0] < -0.2 else ids[40:], ids, pts, cam,
                cam_down_world=np.array([0.0, 1.0, 0.0]), free_width_m=width,
            )  # fmt: skip
        reasons[direction] = det._position_evidence(cand, path[-1])
        if direction == "doorway":
            assert 29 <= det._entered <= 31  # the entry is dated at the doorway (x = -0.1 .. 0.1 m)
    assert reasons == {"motion": "not_moving_into_new", "doorway": ""}


def test_doorway_width_limits_single_and_double_doors() -> None:
    """The doorway test on a free-width profile along 6 m of travel with its narrowest point at 3 m: an
    ordinary door (up to 1.6 m) needs the way 25 % wider on both sides, double doors (up to 1.8 m) 50 %."""
    from vision_submaps.areas.detector import PersistentAreaDetector

    travelled = np.round(np.arange(61) * 0.1, 6)

    def door(narrowest: float, around: float, **cfg: float) -> int | None:
        det = PersistentAreaDetector(AreaConfig(**cfg))  # type: ignore[arg-type]
        widths = np.full(61, around)
        widths[29:32] = narrowest  # a 0.2 m deep passage at 2.9-3.1 m
        widths[:5] = np.nan  # no width at the start (unknown is no evidence)
        det._track_width = list(widths)
        return det._doorway(travelled)

    assert door(1.0, 1.3) == 29  # an ordinary door: 30 % wider on both sides
    assert door(1.5, 2.2) == 29  # 47 %
    assert door(1.65, 3.5) == 29  # double doors (1.8 m, read 0.15 m narrower) between two rooms
    assert door(1.65, 2.2) is None  # 33 %: not enough for a double door
    assert door(1.75, 2.6) is None  # 2.6 < 1.75 * 1.5
    assert door(1.75, 2.65) == 29
    assert door(2.0, 2.5) is None  # a corridor's narrower stretch
    assert door(1.95, 4.0) is None  # wider than a double door: a gap between furniture
    assert door(1.95, 4.0, doorway_wide_max_width_m=2.0) == 29
    assert door(1.65, 3.5, doorway_wide_max_width_m=0.0) is None  # the wide tier switched off


def test_the_passage_through_a_point_spans_a_step_on_either_side() -> None:
    from vision_submaps.areas.detector import _passage

    fine = np.column_stack([np.arange(0.0, 3.0, 0.05), np.zeros(60)])
    fine_m = fine[:, 0] - fine[0, 0]  # a straight track: metres travelled = x
    np.testing.assert_allclose(_passage(fine, fine_m, 30, 1.0), [1.0, 0.0], atol=1e-9)  # 0.5 m either side
    coarse = np.column_stack([np.arange(0.0, 4.8, 0.6), np.zeros(8)])  # steps longer than half the length
    coarse_m = coarse[:, 0]
    np.testing.assert_allclose(_passage(coarse, coarse_m, 4, 1.0), [1.2, 0.0], atol=1e-9)
    np.testing.assert_allclose(_passage(coarse, coarse_m, 0, 1.0), [0.6, 0.0], atol=1e-9)  # the track's ends
    np.testing.assert_allclose(_passage(coarse, coarse_m, 7, 1.0), [0.6, 0.0], atol=1e-9)


def _first_split(case: str, **cfg: Any) -> tuple[int | None, Stream]:
    s = make_stream(case, seed=0)
    det = make_area_detector(AreaConfig(**cfg))
    for f in range(len(s)):
        if det.update(**s.frame_inputs(f)).split:
            return f, s
    return None, s


def test_camera_level_and_crossing_dips_options_keep_a_static_camera_whole() -> None:
    for opts in ({"camera_level": "deepest_crossed"}, {"crossing_dips": 3}):
        assert _first_split("static", **opts)[0] is None
    with pytest.raises(ConfigError):
        AreaConfig.from_dict({"camera_level": "shallowest"})


@pytest.mark.slow
def test_camera_level_and_crossing_dips_options_at_the_doorway_and_in_one_room() -> None:
    """Tolerating camera-test dips can only accept a cut earlier (every run of 12 passes still counts); both
    options split within 1 m of the doorway and never in the single room."""
    base, s = _first_split("room_corridor")
    t = s.transitions[0][0]
    for opts in ({"camera_level": "deepest_crossed"}, {"crossing_dips": 3}):
        first, _ = _first_split("room_corridor", **opts)
        assert first is not None and abs(s.travelled_m[first] - s.travelled_m[t]) <= 1.0
        assert _first_split("single_room", **opts)[0] is None
    dips, _ = _first_split("room_corridor", crossing_dips=3)
    assert base is not None and dips is not None and dips <= base


def test_persistence_covers_the_same_time_at_any_frame_rate() -> None:
    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.run.pipeline import Pipeline, PipelineConfig

    cfg = AreaConfig()
    assert (cfg.persist_runs, cfg.crossing_runs, cfg.persist_rate_hz) == (12, 12, 20.0)
    assert cfg.at_rate(20.0) == cfg
    assert (cfg.at_rate(10.0).persist_runs, cfg.at_rate(10.0).crossing_runs) == (6, 6)
    assert cfg.at_rate(30.0).persist_runs == 18 and cfg.at_rate(15.0).persist_runs == 9
    assert cfg.at_rate(5.0).persist_runs == 6  # never fewer than persist_min_runs ...
    assert AreaConfig(persist_runs=4, crossing_runs=3).at_rate(40.0).persist_runs == 4  # ... nor than asked
    assert cfg.at_rate(float("nan")) == cfg and AreaConfig(persist_rate_hz=0.0).at_rate(10.0) == AreaConfig(
        persist_rate_hz=0.0
    )
    with pytest.raises(ConfigError, match="persist_rate_hz"):
        AreaConfig(persist_rate_hz=-1.0)
    # The pipeline builds its detector for the sequence's rate; the configuration it records stays as given.
    rig = StereoRig.rectified(640, 480, focal_px=400.0, baseline_m=0.12)
    pipe = Pipeline(rig, PipelineConfig(), rate_hz=10.0)
    assert pipe.detector.config.persist_runs == 6 and pipe.cfg.areas.persist_runs == 12
    assert Pipeline(rig, PipelineConfig()).detector.config.persist_runs == 12
