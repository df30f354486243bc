"""Free space on the floor plan from range scans: an occupancy grid and the width of the way at the camera.

Region landmarks lie on textured surfaces and say little about where one can walk; a doorway has no landmark
on it. This stage gives the area detector the free-space cue of a doorway: the free width across the
camera's path, which narrows to the opening's width where the camera walks through a door and stays at the
corridor's width along a corridor. Its input is the front end's virtual 2D range scans of the stereo pairs
(:mod:`vision_submaps.frontend.rangescan`); its settings are :class:`~vision_submaps.areas.config.FreeSpaceConfig`
(the ``freespace`` subsection of a run's ``areas`` section).

1. :class:`FreeSpaceMap` (world frame, floor plan). A log-odds occupancy grid of ``cell_m`` cells on the
   plane orthogonal to the vertical given at the first scan. Each scan ray marks the cells it crosses as
   free up to ``1 - free_margin`` of its range (stereo depth error grows with range: the margin keeps a
   wall's cells from being cleared by rays that overshoot it) and its end cell as occupied. The grid grows
   as the camera moves.
2. :meth:`FreeSpaceMap.free_width` (world frame). Through a point, across a direction of travel: the length
   of the contiguous run of free cells on the line orthogonal to the direction (a one-cell gap is bridged).
   At a door it is the door's width (the wall beside the opening was seen from the approach; its cells are
   not free); in a corridor the corridor's width.

:class:`FreeSpace` runs 1-2 per frame for the pipeline: it integrates the frame's scan (the pipeline scans
every ``every_frames``-th pair) with the camera pose and reports the free width at the camera, across its
direction of travel over the last ``heading_window_m`` (NaN while the camera has not moved that far, or when
its cell was never seen free). The widths are causal: each uses only the scans up to its frame.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.geometry import transform_points

from .config import FreeSpaceConfig

Array = NDArray[np.float64]


class FreeSpaceMap:
    """Log-odds occupancy grid of the floor plan, grown as needed (see the module docstring).

    Args:
        down_world: (3,) the vertical (downwards) in the world frame; the grid lies in the plane orthogonal
            to it through the world origin.
        cfg: parameters.
    """

    def __init__(self, down_world: Array, cfg: FreeSpaceConfig | None = None) -> None:
        self.cfg = cfg or FreeSpaceConfig()
        d = np.asarray(down_world, dtype=np.float64).reshape(3)
        d = d / np.linalg.norm(d)
        helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(d, helper)
        e1 /= np.linalg.norm(e1)
        self.basis = np.stack([e1, np.cross(d, e1)])  # (2, 3) world -> floor plan
        self.origin = np.zeros(2)  # floor-plan coordinates of cell (0, 0)'s corner
        self.logodds: NDArray[np.float32] = np.zeros((0, 0), dtype=np.float32)
        # Offsets of the cell centres within bound_radius_m of a point (the three-state bound test), metres.
        r, c = self.cfg.bound_radius_m, self.cfg.cell_m
        du, dv = np.meshgrid(*2 * [np.arange(-r, r + 0.5 * c, c)])
        near = (du**2 + dv**2) <= r * r + 1e-12
        self._disc = np.stack([du[near], dv[near]], axis=1)

    def to_plan(self, P: Array) -> Array:
        """World points (..., 3) -> floor-plan coordinates (..., 2), metres."""
        return np.asarray(P, dtype=np.float64) @ self.basis.T

    def _ensure(self, lo: Array, hi: Array) -> None:
        """Grow the grid to cover the floor-plan box [lo, hi] (with a margin)."""
        c = self.cfg.cell_m
        if self.logodds.size:
            cur_lo = self.origin
            cur_hi = self.origin + np.array(self.logodds.shape) * c
            if np.all(lo >= cur_lo) and np.all(hi <= cur_hi):
                return
            lo = np.minimum(lo, cur_lo)
            hi = np.maximum(hi, cur_hi)
        margin = 4.0
        new_lo = np.floor((lo - margin) / c) * c
        new_shape = tuple(int(v) for v in np.ceil((hi + margin - new_lo) / c))
        grid = np.zeros(new_shape, dtype=np.float32)
        if self.logodds.size:
            off = np.round((self.origin - new_lo) / c).astype(int)
            h, w = self.logodds.shape
            grid[off[0] : off[0] + h, off[1] : off[1] + w] = self.logodds
        self.origin, self.logodds = new_lo, grid

    def integrate(self, points_world: Array, cam_world: Array) -> None:
        """Add one scan: rays from the camera centre to the scan points (both world frame, metres)."""
        cfg = self.cfg
        c = self.to_plan(np.asarray(cam_world, dtype=np.float64).reshape(3))
        p = self.to_plan(np.asarray(points_world, dtype=np.float64).reshape(-1, 3))
        v = p - c
        r = np.linalg.norm(v, axis=1)
        keep = (r > 2.0 * cfg.cell_m) & (r <= cfg.max_ray_m)
        if not np.any(keep):
            return
        v, r = v[keep], r[keep]
        self._ensure(np.minimum(c, (c + v).min(axis=0)), np.maximum(c, (c + v).max(axis=0)))
        u = v / r[:, None]
        steps = np.arange(0.0, float(r.max()), 0.5 * cfg.cell_m)
        free_to = r * (1.0 - cfg.free_margin) - cfg.cell_m
        mask = steps[None, :] < free_to[:, None]
        pts = c + u[:, None, :] * steps[None, :, None]
        # The grid covers every ray (``_ensure``): all cells are inside.
        width = self.logodds.shape[1]
        free_ij, hit_ij = self._cells(pts[mask]), self._cells(c + v)
        hits = np.unique(hit_ij[:, 0] * width + hit_ij[:, 1])
        free = np.setdiff1d(free_ij[:, 0] * width + free_ij[:, 1], hits)
        # Only the cells of this scan change, and they move one way each: clamped there (the others are already
        # within the bounds), so the cost does not grow with the map.
        flat = self.logodds.reshape(-1)
        flat[free] = np.maximum(flat[free] - cfg.miss_logodds, -cfg.clamp_logodds)
        flat[hits] = np.minimum(flat[hits] + cfg.hit_logodds, cfg.clamp_logodds)

    def _cells(self, q: Array) -> NDArray[np.int64]:
        """(n, 2) grid indices of floor-plan points (n, 2)."""
        return np.floor((q - self.origin) / self.cfg.cell_m).astype(np.int64)

    def _logodds_at(self, q_plan: Array) -> NDArray[np.float32]:
        """Log-odds of the cells of floor-plan points (n, 2); 0 (unobserved) outside the grid."""
        q = np.asarray(q_plan, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(q.shape[0], dtype=np.float32)
        if not self.logodds.size:
            return out
        ij = self._cells(q)
        h, w = self.logodds.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < h) & (ij[:, 1] < w)
        out[inside] = self.logodds[ij[inside, 0], ij[inside, 1]]
        return out

    def is_free(self, q_plan: Array) -> NDArray[np.bool_]:
        """Whether floor-plan points (n, 2) lie in free cells (outside the grid: not free)."""
        return self._logodds_at(q_plan) < self.cfg.free_logodds

    def is_occupied(self, q_plan: Array) -> NDArray[np.bool_]:
        """Whether floor-plan points (n, 2) lie in cells observed occupied (outside the grid: not occupied)."""
        return self._logodds_at(q_plan) > self.cfg.occupied_logodds

    def free_width(self, position_world: Array, direction_world: Array) -> float:
        """Free width through a point across a direction, metres (see the module docstring).

        Args:
            position_world: (3,) the point, world frame, metres.
            direction_world: (3,) the direction of travel (any length; only its horizontal part is used).

        Returns:
            The length of the free run through the point orthogonal to the direction (inf when it is longer
            than ``max_width_m``, or, with ``three_state``, when a side ends in unobserved cells), or NaN when
            the point's cell is not free or the direction is vertical.
        """
        return self.free_width_bounds(position_world, direction_world)[0]

    def free_width_bounds(self, position_world: Array, direction_world: Array) -> tuple[float, float]:
        """:meth:`free_width` and a lower bound of the true width: equal to it, except where a side ends in
        unobserved cells (``three_state``; the width is then inf, "not bounded by what was seen") — the lower
        bound is the observed free run, since the way is at least that wide, however far it goes beyond."""
        cfg = self.cfg
        q = self.to_plan(np.asarray(position_world, dtype=np.float64).reshape(3))
        t = self.to_plan(np.asarray(direction_world, dtype=np.float64).reshape(3))
        if float(np.linalg.norm(t)) < 1e-9:
            return math.nan, math.nan
        t = t / np.linalg.norm(t)
        n = np.array([-t[1], t[0]])
        step = 0.5 * cfg.cell_m
        s = np.arange(step, 0.5 * cfg.max_width_m + step, step)
        if not bool(self.is_free(q)[0]):
            return math.nan, math.nan
        total = 0.0
        unseen = False
        for sign in (1.0, -1.0):
            blocked = ~self.is_free(q + sign * s[:, None] * n[None, :])
            # The run ends at three blocked samples in a row: a single unobserved cell (two samples) inside
            # free space is bridged.
            stop = blocked[:-2] & blocked[1:-1] & blocked[2:]
            if not np.any(stop):
                return math.inf, math.inf
            run = int(np.argmax(stop))
            if cfg.three_state and not self._bounded(q + sign * float(s[run]) * n):
                unseen = True  # this side ends in space never seen: no evidence of a narrow way
            total += float(s[run]) - 0.5 * step
        return (math.inf, total) if unseen else (total, total)

    def gap_width(self, position_world: Array, direction_world: Array) -> float:
        """Width of the narrowest gap between observed obstacles through a point, metres: the critical line
        of the generalised Voronoi diagram when the point lies on it (Thrun 1998).

        The nearest observed occupied cell within ``0.5 * max_width_m`` is one side of the gap; the nearest
        occupied cell within 45 degrees of the opposite direction is the other; the width is the distance
        between the two cells' facing edges. Unlike :meth:`free_width` the gap's direction is set by the
        obstacles, not by the direction of travel, and unobserved cells never bound it.

        Args:
            position_world: (3,) the point, world frame, metres.
            direction_world: (3,) the direction of travel; a gap whose line is within 45 degrees of it (a
                wall ahead, another behind) is no passage across the way.

        Returns:
            The width; inf when no observed obstacle bounds one side (or the gap lies along the way); NaN when
            the point's cell is not free or the direction is vertical.
        """
        cfg = self.cfg
        q = self.to_plan(np.asarray(position_world, dtype=np.float64).reshape(3))
        t = self.to_plan(np.asarray(direction_world, dtype=np.float64).reshape(3))
        if float(np.linalg.norm(t)) < 1e-9 or not bool(self.is_free(q)[0]) or not self.logodds.size:
            return math.nan
        t = t / np.linalg.norm(t)
        r, c = 0.5 * cfg.max_width_m, cfg.cell_m
        lo = np.maximum(np.floor((q - r - self.origin) / c).astype(int), 0)
        hi = np.minimum(np.ceil((q + r - self.origin) / c).astype(int), np.array(self.logodds.shape))
        occ = np.argwhere(self.logodds[lo[0] : hi[0], lo[1] : hi[1]] > cfg.occupied_logodds)
        if not occ.size:
            return math.inf
        d = self.origin + (occ + lo + 0.5) * c - q
        dist = np.linalg.norm(d, axis=1)
        near = dist <= r
        d, dist = d[near], dist[near]
        if not dist.size:
            return math.inf
        first = int(np.argmin(dist))
        u = d[first] / dist[first]
        opposite = (d @ u) <= -math.sqrt(0.5) * dist
        if not np.any(opposite):
            return math.inf
        second = int(np.flatnonzero(opposite)[np.argmin(dist[opposite])])
        chord = d[second] - d[first]
        length = float(np.linalg.norm(chord))
        if abs(float(chord @ t)) > math.sqrt(0.5) * length:
            return math.inf
        return max(length - c, 0.0)

    def _bounded(self, end_plan: Array) -> bool:
        """Whether an observed occupied cell lies within ``bound_radius_m`` of a free run's end (floor plan)."""
        return bool(np.any(self.is_occupied(np.asarray(end_plan, dtype=np.float64)[None, :] + self._disc)))


class FreeSpace:
    """The per-frame free-space stage of the pipeline: grid plus the free width at the camera.

    Args:
        cfg: parameters.
    """

    def __init__(self, cfg: FreeSpaceConfig | None = None) -> None:
        self.cfg = cfg or FreeSpaceConfig()
        self.map: FreeSpaceMap | None = None
        #: The lower bound of the last width :meth:`update` returned (metres; NaN: unknown).
        self.lower_m = math.nan
        # The last ``heading_window_m`` of the camera track: (distance travelled, position) per frame.
        self._track: deque[tuple[float, Array]] = deque()

    def update(self, scan_cam: Array | None, T_world_cam: Array, down_world: Array) -> float:
        """Integrate the frame's scan (if any) and return the free width at the camera.

        Args:
            scan_cam: (M, 3) the frame's range scan (:func:`vision_submaps.frontend.rangescan.range_scan`),
                camera frame, metres (None: not scanned).
            T_world_cam: (4, 4) the camera pose.
            down_world: (3,) the vertical (downwards) in the world frame; fixes the grid's plane at the
                first call.

        Returns:
            The free width across the recent direction of travel at the camera, metres (NaN: unknown);
            :attr:`lower_m` then holds its lower bound (:meth:`FreeSpaceMap.free_width_bounds`).
        """
        T = np.asarray(T_world_cam, dtype=np.float64)
        cam = T[:3, 3].copy()
        if self.map is None:
            self.map = FreeSpaceMap(down_world, self.cfg)
        if scan_cam is not None and len(scan_cam):
            self.map.integrate(transform_points(T, scan_cam), cam)
        s = self._track[-1][0] + float(np.linalg.norm(cam - self._track[-1][1])) if self._track else 0.0
        self._track.append((s, cam))
        while len(self._track) > 2 and s - self._track[1][0] >= self.cfg.heading_window_m:
            self._track.popleft()
        s0, start = self._track[0]
        self.lower_m = math.nan
        if s - s0 < self.cfg.heading_window_m:
            return math.nan
        if self.cfg.width == "gap":
            self.lower_m = self.map.gap_width(cam, cam - start)
            return self.lower_m
        width, self.lower_m = self.map.free_width_bounds(cam, cam - start)
        return width
