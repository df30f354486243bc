"""New-area detection on seeded covisibility streams (perfect data association)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from vision_submaps.areas.config import AreaConfig
from vision_submaps.areas.inputs import AreaInput
from vision_submaps.areas.registry import make_area_detector
from vision_submaps.areas.topology import TopologicalMap
from vision_submaps.core.config import from_dict
from vision_submaps.core.errors import ConfigError
from vision_submaps.synthetic.streams import Stream, make_stream


def _run(case: str, detector: str) -> tuple[list[int], Stream]:
    s = make_stream(case, seed=0)
    det = make_area_detector(AreaConfig(detector=detector))
    splits = [f for f in range(len(s)) if det.update(AreaInput(**s.frame_inputs(f))).split]
    return splits, s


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
        d = det.update(AreaInput(**inp))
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
        d = det.update(AreaInput(**s.frame_inputs(f), cam_down_world=T[:3, 1], free_width_m=w))
        if d.split:
            entries.append(d.entered_frame)
    return entries


@pytest.mark.slow
def test_measured_but_unknown_free_space_is_no_doorway() -> None:
    """Free space that is measured but unknown at every frame (unusable dense stereo: widths NaN) gives the
    doorway test no evidence: no split, where the landmark tests alone (no widths given at all) split."""
    import math

    s = make_stream("room_corridor", seed=0, density_per_m=3.0)
    stop = s.transitions[0][0] + 80
    splits = {}
    for label, width in (("unknown", math.nan), ("not given", None)):
        det = make_area_detector(AreaConfig())
        splits[label] = sum(
            det.update(
                AreaInput(**s.frame_inputs(f), cam_down_world=s.T_world_cam(f)[:3, 1], free_width_m=width)
            ).split
            for f in range(stop)
        )
    assert splits == {"unknown": 0, "not given": 1}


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
    # Node 80: seen alone, zero degree.
    det.update(AreaInput(0, ids[80:], ids, pts, np.zeros(3), free_width_m=2.0))
    for f in range(1, 60):
        c = min(75, f)
        d = det.update(
            AreaInput(
                f, ids[max(0, c - 10) : c + 5], ids, pts, np.array([0.1 * f, 0.0, 1.0]), free_width_m=2.0
            )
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
        d = det.update(AreaInput(**s.frame_inputs(f)))
        if d.split:
            assert d.new_map_ids.size >= 10 and d.closed_map_ids.size >= 10
            assert np.intersect1d(d.new_map_ids, d.closed_map_ids).size == 0
            assert np.isfinite(d.ncut) and d.ncut <= 0.3 and d.lambda2 <= 0.25
            assert set(det.graph.node_ids().tolist()) <= set(d.new_map_ids.tolist())
            break
    else:
        pytest.fail("paper detector never split")


def test_split_dates_the_entry_before_the_decision() -> None:
    s = make_stream("room_corridor", seed=0)
    det = make_area_detector(AreaConfig())
    d = next(
        (d for d in (det.update(AreaInput(**s.frame_inputs(f))) for f in range(len(s))) if d.split), None
    )
    assert d is not None, "no split on the room -> corridor stream"
    # The decision waits for the evidence to persist; the entry is dated at the crossing, earlier.
    assert d.entered_frame < d.frame
    assert d.frame - d.entered_frame >= AreaConfig().persist_runs - 1


def _first_split(case: str, **cfg: Any) -> tuple[int | None, Stream]:
    s = make_stream(case, seed=0)
    det = make_area_detector(AreaConfig(**cfg))
    for f in range(len(s)):
        if det.update(AreaInput(**s.frame_inputs(f))).split:
            return f, s
    return None, s


def test_removed_settings_are_named_with_the_reason() -> None:
    for key in ("camera_level", "crossing_dips", "adaptive"):
        with pytest.raises(ConfigError, match=f"'experimental.{key}' was removed"):
            from_dict(AreaConfig, {"experimental": {key: 1}})
    with pytest.raises(ConfigError, match="'crossing_runs' was removed: the camera tests must hold in all"):
        from_dict(AreaConfig, {"crossing_runs": 3})
