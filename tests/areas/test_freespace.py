"""Free space on the floor plan: free widths of exact and rendered range scans against the floor plan."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vision_submaps.areas.config import FreeSpaceConfig
from vision_submaps.areas.freespace import FreeSpace, FreeSpaceMap
from vision_submaps.frontend.rangescan import range_scan
from vision_submaps.synthetic.streams import make_stream

DOWN_STREAM = np.array([0.0, 0.0, -1.0])  # the streams' world z is up


def test_free_width_at_the_door_and_along_the_corridor() -> None:
    # Exact scans of the room -> corridor floor plan (door 1.0 m wide, corridor 2.0 m wide).
    s = make_stream("room_corridor", seed=0)
    fs = FreeSpace()
    scans = [s.range_scan(f) if f % 2 == 0 else None for f in range(len(s))]  # integrated every 2nd frame
    w = np.array([fs.update(scans[f], s.T_world_cam(f), DOWN_STREAM) for f in range(len(s))])
    t = s.transitions[0][0]  # first frame inside the corridor: the camera is in the door gap
    door = s.plan.doors[0]
    assert door.width_m == pytest.approx(1.0)
    # The walls have no thickness: the narrowest width is met in the door's plane (frames t-1, t).
    at_door = w[t - 1 : t + 1]
    assert np.all(np.abs(at_door - door.width_m) <= 0.1), at_door
    # Along the corridor (from 1 m to 5 m past the door) the width is the corridor's, less the free margin.
    d = s.travelled_m - s.travelled_m[t]
    corridor = w[(d > 1.0) & (d < 5.0)]
    assert np.all(np.abs(corridor - 2.0) <= 0.3), corridor
    # In the room no point of the walk is as narrow as the door (past the first 2 m, where the grid holds
    # only the cone of the first views); where a side was never observed the way is open (inf).
    room = w[(d < -1.0) & (s.travelled_m > 2.0) & ~np.isnan(w)]
    assert room.size > 100 and float(room.min()) > 1.5 * door.width_m


def test_free_space_map_grows_and_marks_rays() -> None:
    m = FreeSpaceMap(DOWN_STREAM, FreeSpaceConfig(cell_m=0.1, free_margin=0.0))
    # One ray along +x from the origin to a wall at 3 m, then one far outside the first grid's extent.
    m.integrate(np.array([[3.0, 0.0, 0.0]]), np.zeros(3))
    q_free = m.to_plan(np.array([[1.5, 0.0, 0.0]]))
    q_unknown = m.to_plan(np.array([[1.5, 1.0, 0.0]]))
    assert bool(m.is_free(q_free)[0]) and not bool(m.is_free(q_unknown)[0])
    m.integrate(np.array([[30.0, 20.0, 0.0]]), np.array([28.0, 20.0, 0.0]))
    assert bool(m.is_free(q_free)[0])  # kept through the growth
    assert bool(m.is_free(m.to_plan(np.array([[29.0, 20.0, 0.0]])))[0])
    assert math.isnan(m.free_width(np.array([1.5, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])))


@pytest.mark.slow
def test_rendered_doorway_is_the_narrowest_point(tmp_path: Path) -> None:
    # Real dense stereo on rendered frames (ground-truth poses): the lab -> north corridor door of ring/loop.
    from vision_submaps.core.formats import read_tum
    from vision_submaps.datasets.sequence import open_sequence
    from vision_submaps.synthetic import cached_sequence

    seq_dir = Path(cached_sequence("ring", "loop", frames=80, stride=2))
    seq = open_sequence(seq_dir)
    _, T = read_tum(seq_dir / "groundtruth" / "poses.tum")
    fs = FreeSpace(FreeSpaceConfig())
    w = np.array(
        [fs.update(range_scan(f.left, f.right, seq.rectified_rig), T[f.index], T[0][:3, 1]) for f in seq]
    )
    centres = T[: w.size, :3, 3]
    door_x = 6.0  # the lab's east wall (world file ring.yaml), door 1.4 m wide
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centres, axis=0), axis=1))])
    w[travelled < 2.0] = np.nan  # the first views' cone
    k = int(np.nanargmin(w))
    assert abs(float(centres[k, 0]) - door_x) <= 0.3
    assert abs(float(w[k]) - 1.4) <= 0.25


# -- three states: free, occupied, never observed ---------------------------------------------------------------


#: Wall segments (floor plan, metres) of the three-state cases: a 6 m wide room seen down its length; a wall
#: at x = 3 with a 0.9 m opening; a 5 x 5 m room with a cabinet 0.5 m to the left of the path.
WIDE_ROOM = [((-1.0, -3.0), (8.0, -3.0)), ((-1.0, 3.0), (8.0, 3.0)), ((8.0, -3.0), (8.0, 3.0))]
DOOR_WALL = [((3.0, -3.0), (3.0, -0.45)), ((3.0, 0.45), (3.0, 3.0)), ((8.0, -3.0), (8.0, 3.0))]
CABINET_ROOM = [
    ((-1.0, -2.5), (6.0, -2.5)),
    ((-1.0, 2.5), (6.0, 2.5)),
    ((6.0, -2.5), (6.0, 2.5)),
    ((2.0, 0.5), (3.0, 0.5)),
    ((2.0, 0.5), (2.0, 1.0)),
    ((3.0, 0.5), (3.0, 1.0)),
    ((2.0, 1.0), (3.0, 1.0)),
]


def _scan(cam_xy: np.ndarray, walls: list[tuple[tuple[float, float], tuple[float, float]]], half_fov_deg: float,
          n_rays: int = 241, max_range_m: float = 8.0) -> np.ndarray:  # fmt: skip
    """Exact hit points (world, z = 0) of rays from ``cam_xy`` looking along +x against wall segments."""
    ang = np.radians(np.linspace(-half_fov_deg, half_fov_deg, n_rays))
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    best = np.full(n_rays, np.inf)
    for (ax, ay), (bx, by) in walls:
        e = np.array([bx - ax, by - ay])
        den = d[:, 0] * e[1] - d[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.array([ax, ay]) - cam_xy
            t = (w[0] * e[1] - w[1] * e[0]) / den
            u = (w[0] * d[:, 1] - w[1] * d[:, 0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1) & (t <= max_range_m)
        best = np.where(ok & (t < best), t, best)
    hit = np.isfinite(best)
    pts = cam_xy + d[hit] * best[hit, None]
    return np.column_stack([pts, np.zeros(int(hit.sum()))])


def _widths_along_x(
    walls: list, half_fov_deg: float, xs: np.ndarray, three_state: bool = True, measure: str = "chord"
) -> np.ndarray:
    """Widths (``measure``: free_width or gap_width) across +x at each x of a straight walk along y = 0 that
    scans ahead at every step."""
    m = FreeSpaceMap(DOWN_STREAM, FreeSpaceConfig(three_state=three_state))
    width = m.gap_width if measure == "gap" else m.free_width
    out = []
    for x in xs:
        cam = np.array([x, 0.0])
        m.integrate(_scan(cam, walls, half_fov_deg), np.array([x, 0.0, 0.0]))
        out.append(width(np.array([x, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])))
    return np.array(out)


def test_unobserved_sides_give_no_narrow_way() -> None:
    # A narrow view (±10°) down a wide room: beside the camera the floor was never seen. Two states read the
    # edge of the seen cone as a narrow way (a false doorway); three states leave those sides open.
    xs = np.arange(0.0, 5.0, 0.25)
    two = _widths_along_x(WIDE_ROOM, 10.0, xs, three_state=False)
    three = _widths_along_x(WIDE_ROOM, 10.0, xs, three_state=True)
    assert np.nanmin(two[xs >= 1.0]) < 1.6  # what the doorway test would take for a door
    assert np.all(np.isinf(three[xs >= 1.0]) | np.isnan(three[xs >= 1.0]))
    # The lower bound of such a width is the observed part of the run: the seen cone's chord, no more.
    m = FreeSpaceMap(DOWN_STREAM, FreeSpaceConfig())
    for x in xs[xs <= 3.0]:
        m.integrate(_scan(np.array([x, 0.0]), WIDE_ROOM, 10.0), np.array([x, 0.0, 0.0]))
    width, lower = m.free_width_bounds(np.array([3.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    assert np.isinf(width) and 0.0 < lower == np.float64(lower) < 1.6


def test_observed_jambs_give_the_door_width() -> None:
    # A wall at x = 3 with a 0.9 m opening, seen from the approach; in the door's plane the way is the opening.
    xs = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    three = _widths_along_x(DOOR_WALL, 38.0, xs, three_state=True)
    assert abs(three[-1] - 0.9) <= 0.1, three


def test_walking_past_a_cabinet_is_no_doorway() -> None:
    # A 5 x 5 m room with a cabinet 0.5 m to the left of the path: the way there is bounded by the cabinet on
    # one side only; on the other it is open, or as wide as the room. Nowhere is it as narrow as a door.
    xs = np.arange(0.0, 4.5, 0.25)
    three = _widths_along_x(CABINET_ROOM, 38.0, xs, three_state=True)
    finite = three[np.isfinite(three)]
    assert finite.size == 0 or float(finite.min()) > 1.8, three


# -- the gap between observed obstacles (a critical line of the Voronoi diagram) -----------------------------


def test_gap_width_unobserved_sides_give_no_narrow_way() -> None:
    xs = np.arange(0.0, 5.0, 0.25)
    gap = _widths_along_x(WIDE_ROOM, 10.0, xs, measure="gap")
    finite = gap[np.isfinite(gap)]
    assert finite.size == 0 or float(finite.min()) > 1.8, gap


def test_gap_width_between_observed_jambs_is_the_door_width() -> None:
    xs = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    gap = _widths_along_x(DOOR_WALL, 38.0, xs, measure="gap")
    assert abs(gap[-1] - 0.9) <= 0.1, gap
    assert np.all(gap[:3] > 1.8), gap  # a metre and more before the wall the way is not narrow


def test_gap_width_past_a_cabinet_is_no_doorway() -> None:
    xs = np.arange(0.0, 4.5, 0.25)
    gap = _widths_along_x(CABINET_ROOM, 38.0, xs, measure="gap")
    finite = gap[np.isfinite(gap)]
    assert finite.size == 0 or float(finite.min()) > 1.8, gap
