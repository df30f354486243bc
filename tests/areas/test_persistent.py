"""The persistent detector's tests on hand-made candidates: floor plan, walking past a cut, doorways."""

from __future__ import annotations

from typing import Any

import numpy as np

from vision_submaps.areas import AreaConfig, DoorwayConfig
from vision_submaps.areas.detector import Candidate
from vision_submaps.areas.inputs import AreaInput
from vision_submaps.areas.persistent import PersistentAreaDetector


def _candidate(points_old: np.ndarray, points_new: np.ndarray, frame: int = 0) -> Any:
    """A level-0 candidate whose cut passes Eq. (8), with old landmarks 0.. and new ones after them."""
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


def test_geometric_tests_work_on_the_floor_plan_when_the_vertical_is_known() -> None:
    rng = np.random.default_rng(5)
    xz = rng.uniform(-3.0, 3.0, (40, 2))
    high = np.column_stack([xz[:20, 0], np.full(20, -1.8), xz[:20, 1]])  # camera frame: y down
    low = np.column_stack([xz[20:, 0], np.full(20, -0.2), xz[20:, 1]])
    cand = _candidate(high, low, frame=0)
    det = PersistentAreaDetector(AreaConfig(min_cluster_size=10))
    # Without a vertical the high and low landmarks are cleanly separated by a horizontal plane ...
    plane = det._geometry(cand).plane
    assert plane is not None and plane[2] == 0.0 and abs(float(plane[0][1])) > 0.99
    ids = np.arange(40)
    det.update(
        AreaInput(0, ids, ids, np.vstack([high, low]), np.zeros(3), cam_down_world=np.array([0.0, 1.0, 0.0]))
    )
    # ... which is no area boundary: on the floor plan the two groups overlap, and the plane is vertical.
    plane = det._geometry(cand).plane
    assert plane is not None and plane[2] > 0.2 and abs(float(plane[0][1])) < 1e-9


def test_a_cluster_beside_the_path_is_not_left_by_walking_past_it() -> None:
    from dataclasses import replace as dc_replace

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
                AreaInput(
                    f,
                    ids[:30] if f < 15 else ids[30:],
                    ids,
                    pts,
                    cam,
                    cam_down_world=np.array([0.0, 1.0, 0.0]),
                )
            )
        reason = det._position_evidence(cand, cam)
        # The cut runs along the path (separating normal across it): walking past the wall is not leaving.
        assert (reason == "not_moving_into_new") == expected, reason


def test_a_turn_right_after_the_door_still_crosses_through_the_doorway() -> None:
    """The camera walks 3 m along +x through a 1 m doorway at x = 0, then turns to +z: measured along its last
    metre of travel it walks beside the cut; measured along its path through the doorway it has left the room."""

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
    cfg = AreaConfig(min_cluster_size=10, persist_runs=10_000)  # never splits by itself
    reasons = {}
    # With no free widths the boundaries are measured along the last metre of travel; with the doorway's
    # narrow free width, along the path through the doorway.
    for direction in ("motion", "doorway"):
        det = PersistentAreaDetector(cfg)
        for f, cam in enumerate(path):
            width = 1.0 if abs(cam[0]) < 0.15 and cam[2] == 0.0 else 2.5  # the doorway's narrow free width
            det.update(
                AreaInput(
                    f, ids[:40] if cam[0] < -0.2 else ids[40:], ids, pts, cam,
                    cam_down_world=np.array([0.0, 1.0, 0.0]),
                    free_width_m=width if direction == "doorway" else None,
                )
            )  # fmt: skip
        reasons[direction] = det._position_evidence(cand, path[-1])
        if direction == "doorway":
            assert 29 <= det._entered <= 31  # the entry is dated at the doorway (x = -0.1 .. 0.1 m)
    assert reasons == {"motion": "not_moving_into_new", "doorway": ""}


def test_doorway_width_limits_single_and_double_doors() -> None:
    """The doorway test on a free-width profile along 6 m of travel with its narrowest point at 3 m: an
    ordinary door (up to 1.6 m) needs the way 25 % wider on both sides, double doors (up to 1.8 m) 50 %."""
    travelled = np.round(np.arange(61) * 0.1, 6)

    def door(narrowest: float, around: float, beyond_seen: float | None = None, **cfg: float) -> int | None:
        det = PersistentAreaDetector(AreaConfig(doorway=DoorwayConfig(**cfg)))
        widths = np.full(61, around)
        widths[29:32] = narrowest  # a 0.2 m deep passage at 2.9-3.1 m
        widths[:5] = np.nan  # no width at the start (unknown is no evidence)
        lower = widths.copy()
        if beyond_seen is not None:  # beyond the passage a side of the way was never observed
            widths[32:] = np.inf
            lower[32:] = beyond_seen  # the observed part of the width
        det._track_width = list(widths)
        det._track_lower = list(lower)
        return det._doorway(travelled)

    assert door(1.0, 1.3) == 29  # an ordinary door: 30 % wider on both sides
    assert door(1.5, 2.2) == 29  # 47 %
    assert door(1.65, 3.5) == 29  # double doors (1.8 m, read 0.15 m narrower) between two rooms
    assert door(1.65, 2.2) is None  # 33 %: not enough for a double door
    assert door(1.75, 2.6) is None  # 2.6 < 1.75 * 1.5
    assert door(1.75, 2.65) == 29
    assert door(2.0, 2.5) is None  # a corridor's narrower stretch
    assert door(1.95, 4.0) is None  # wider than a double door: a gap between furniture
    assert door(1.95, 4.0, wide_max_width_m=2.0) == 29
    assert door(1.65, 3.5, wide_max_width_m=0.0) is None  # the wide tier switched off
    # Beyond the passage one side is unobserved (width inf): only the observed part counts as wider.
    assert door(1.0, 1.3, beyond_seen=0.9) is None  # 0.9 m seen: no evidence of a wider way
    assert door(1.0, 1.3, beyond_seen=1.4) == 29  # 1.4 m seen: at least 40 % wider


def test_a_doorway_crossing_needs_the_cut_on_either_side_of_the_door() -> None:
    """``crossing_evidence="doorway"``: the camera walks along +x through a narrow passage at x = 0. When the
    room behind it and the area beyond are the cut's two sides, the doorway is the crossing; when both sides
    lie beyond the passage (two walls of the room ahead, a gap between furniture passed for a door), it is not."""
    from dataclasses import replace as dc_replace

    rng = np.random.default_rng(13)

    def cluster(x0: float, x1: float, z0: float, z1: float) -> np.ndarray:
        return np.column_stack([rng.uniform(x0, x1, 40), rng.uniform(-1.0, 0.5, 40), rng.uniform(z0, z1, 40)])

    behind, beyond = cluster(-4.0, -0.3, -2.0, 2.0), cluster(0.4, 4.0, -2.0, 2.0)
    near_wall, far_wall = cluster(0.5, 1.5, -2.0, 2.0), cluster(2.5, 4.0, -2.0, 2.0)
    path = [np.array([-3.0 + 0.1 * f, 0.0, 0.0]) for f in range(45)]  # to x = 1.4 m
    cfg = AreaConfig(min_cluster_size=10, persist_runs=10_000, crossing_evidence="doorway")
    reasons = {}
    for name, (old, new) in {"door": (behind, beyond), "same_side": (near_wall, far_wall)}.items():
        pts, ids = np.vstack([old, new]), np.arange(80)
        det = PersistentAreaDetector(dc_replace(cfg))
        for f, cam in enumerate(path):
            width = 0.9 if abs(cam[0]) < 0.15 else 3.0
            det.update(
                AreaInput(
                    f, ids[:40] if cam[0] < 0.0 else ids[40:], ids, pts, cam,
                    cam_down_world=np.array([0.0, 1.0, 0.0]), free_width_m=width,
                )
            )  # fmt: skip
        reasons[name] = det._position_evidence(_candidate(old, new, frame=44), path[-1])
    assert reasons == {"door": "", "same_side": "cut_not_at_doorway"}
