"""The persistent area detector: Eq. (8) plus the evidence that the camera has moved into a new area.

The spectral bisection and Eq. (8) stay at the core (:mod:`vision_submaps.areas.detector`); a split must also
be supported by evidence that a camera has *moved into* the new cluster's region. With perfect data
association the paper's rule alone splits inside single rooms (a forward-moving camera sees one wall at a
time, so walls separate as cleanly as doorways) and 0.6-0.9 m before a doorway (the next area's landmarks
seen through the door form their own cluster). :class:`PersistentAreaDetector` therefore requires, all at
once:

1. *Geometric separation*: the two clusters' landmarks lie on two sides of a plane; two normals are tried
   (Fisher's discriminant direction, which follows elongated clusters such as a corridor beside a room, and
   the difference of the clusters' medians) and the one misclassifying fewest landmarks wins (ties:
   Fisher's) (:func:`vision_submaps.areas.evidence.separating_plane`). Its normal says which way the new
   cluster lies. (A threshold on the landmarks on the wrong side, 15 %, and a view dominance test, 85 % of
   the last ``view_window`` frames' matches in the new cluster, changed no split on either renderer in the
   replay ablation of docs/area_detection.md, with the doorway or with the boundary tests, and were removed.)
2. *Moving into the new side*: the camera's direction of travel — over ``motion_window_m`` of its path
   centred on the doorway of test 3 when one was found (the path that crossed it: a route that turns right
   after a door walks along the cut it has just crossed), else over its last ``motion_window_m`` — points into
   the new cluster's side within 60° of the separating normal (``motion_alignment_min`` 0.5, the cosine): a
   camera walking along a cut, past one wall of the room it is in, does not leave the old cluster's region.
   Two clusters seen from afar are separated by many planes, whose normals can tilt by tens of degrees, but
   the boundary that matters is the one across the camera's path, so that direction is the normal of tests 3
   and 4.
3. *Doorway, at the cut* (``crossing_evidence="doorway"``, the default, where the caller gives the free width
   of the way at the camera, ``free_width_m`` from :mod:`vision_submaps.areas.freespace`): the camera walked
   through a doorway in its last ``doorway.window_m`` (4 m) of travel and is ``doorway.margin_m`` (0.3 m) past
   it: a narrow minimum of the free width (at most ``doorway.max_width_m``, 1.6 m), with the way wider by 25 %
   within 1.5 m before it and again between it and the camera (:meth:`PersistentAreaDetector._doorway`; up to
   ``doorway.wide_max_width_m``, 1.8 m, with the way 50 % wider: double doors, whose opening reads 0.15 m
   narrower in the grid). And the cut lies at that doorway (:meth:`PersistentAreaDetector._cut_at_doorway`):
   along the passage, the old cluster's median at most ``cross_margin_m`` beyond the doorway, the new
   cluster's beyond it. A door joins two areas on either side of the wall it is in; a narrowing inside one
   room has both sides of the cut beyond it. The entry is dated at the doorway. This is the cue the landmarks
   cannot give: none lies on a door frame, and the covisibility graph of a long corridor is a chain whose
   middle is as valid a cut as a doorway, but the corridor keeps its width. Where widths are measured but
   unknown (NaN) there is no evidence and no split. An environment whose areas meet without any narrowing (an
   open-plan hall) is one area; ``crossing_evidence="boundary"`` splits it on the landmarks.
4. *Landmark boundary* (without free widths — covisibility streams, an API caller that gives none — and with
   ``crossing_evidence`` ``"boundary"``, ``"both"`` or ``"either"``): the old area's far boundary along the
   direction of test 2 is the ``boundary.extent_quantile`` quantile of the contiguous bulk of its landmarks'
   projections (:func:`vision_submaps.areas.evidence.far_boundary`; the bulk ends at the first gap wider than
   ``boundary.extent_gap_m``, so far landmarks seen through a door do not push the room's boundary down the next
   corridor). The camera must now lie ``cross_margin_m`` beyond it and have been ``cross_margin_m`` inside it
   since the map began (a static camera never splits), and, with ``boundary.require_left_view_region``, be
   ``cross_margin_m`` beyond every position of a frame that matched mostly old landmarks (walking across a
   room does not leave the region its walls were seen from; going through a door does). The entry is dated
   ``boundary.entry_gap_fraction`` of the way across the gap between the old cluster's far and the new cluster's near
   boundary. ``"both"`` asks this and test 3, ``"either"`` whichever holds first.
5. *Eq. (8) and persistence*: the cut satisfies the paper's thresholds (``ncut_max`` and ``lambda2_max``,
   0.3 and 0.25), and 1-4 hold for ``persist_runs`` consecutive partitions with such a cut (whether their new
   clusters overlap was also asked once, and changed no split): 12 partitions, 0.6 s at 20 Hz with ``partition_every=1``
   (at other frame rates the run scales the count to the same time,
   :meth:`vision_submaps.areas.config.AreaConfig.at_rate`), is long enough that a cut that only appears while
   the camera sweeps past one wall of a room does not survive, and short enough that a door crossing is
   decided within about half a metre of walking. The camera tests (2-4) are asked of the deepest cut that
   passes the graph tests (:meth:`PersistentAreaDetector._decide`).

The geometric tests work on the floor plan when the caller gives the camera's image-down axis
(``cam_down_world``, the pipeline does): its running mean estimates the vertical and every position loses its
vertical component.

How these defaults were chosen, measured on the replayed and validation runs, is in
``docs/experiments/areas-docstrings.md`` and ``docs/area_detection.md``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .config import CrossingEvidence
from .detector import AreaDetector, Candidate
from .evidence import far_boundary, mostly_in, passage, separating_plane

Array = NDArray[np.float64]


@dataclass(frozen=True)
class _Geometry:
    """A candidate's landmark clusters as the geometric tests see them (floor plan when the vertical is known).

    Attributes:
        P_old: (a, 3) old cluster's positions, metres.
        P_new: (b, 3) new cluster's positions, metres.
        plane: :func:`separating_plane` of the two, or None (medians coincide, or a cluster too small).
    """

    P_old: Array
    P_new: Array
    plane: tuple[Array, float, float] | None


class PersistentAreaDetector(AreaDetector):
    """Eq. (8) plus geometric separation, the direction of travel, the doorway at the cut and persistence."""

    name = "persistent"

    def _reset_validation(self) -> None:
        self._streak = 0
        self._cross_hist: deque[bool] = deque(maxlen=self.config.persist_runs)
        self._entered = -1

    def _max_depth(self) -> int:
        return self.config.max_depth

    def _entered_frame(self, frame: int) -> int:
        return self._entered if 0 <= self._entered <= frame else frame

    def _on_no_candidate(self) -> None:
        self._streak = 0
        self._cross_hist.clear()

    def _decide(self, candidates: Iterator[Candidate], cam: Array) -> tuple[bool, str, Candidate | None]:
        """The deepest candidate that passes the graph tests decides; the camera tests are applied to it.

        Level 0 often cuts the old area itself in two (e.g. a room's two halves, one of them together with
        the corridor the camera walks into) while a deeper bisection of the view's side separates the new
        area from everything else. When the camera walks past the first half, level 0 would pass the camera
        tests although the camera is still in the room. The deepest candidate whose cut passes the graph
        tests (Eq. 8, separation) is the most specific to the area the camera is in, so the
        camera tests are asked of it alone: the split waits until the camera has left the whole room, and
        the room is closed whole instead of half.
        """
        cfg = self.config
        passing: list[tuple[Candidate, _Geometry]] = []
        first_reason, first = "", None
        for cand in candidates:
            if first is None:
                first = cand
            geo = self._geometry(cand)
            reason = self._graph_evidence(cand, geo)
            if reason:
                first_reason = first_reason or f"L{cand.level}:{reason}"
                continue
            passing.append((cand, geo))
        if not passing:
            self._streak = 0
            self._cross_hist.clear()
            return False, first_reason, first
        best, best_geo = passing[-1]
        reason = self._position_evidence(best, cam, best_geo)
        # A streak is consecutive partitions with a cut that passes the graph tests. Asking also that their
        # new clusters overlap (Jaccard >= 0.6, the former persist_overlap) changed no split on 21 cases of
        # both renderers: the graph tests and the camera tests already tie the streak to one boundary.
        self._streak += 1
        # Partitions of this streak (the last persist_runs) in which the camera tests held.
        self._cross_hist.append(not reason)
        crossed = sum(self._cross_hist)
        if reason and self._streak >= cfg.persist_runs:
            return False, f"L{best.level}:{reason}", best
        if self._streak < cfg.persist_runs or crossed < cfg.persist_runs:
            return False, f"L{best.level}:persisting_{self._streak}_{crossed}", best
        return True, f"L{best.level}:eq8+evidence", best

    def _geometry(self, cand: Candidate) -> _Geometry:
        """The candidate's clusters on the floor plan and the plane separating them (computed once)."""
        P_old, P_new = self._horizontal(cand.points_old), self._horizontal(cand.points_new)
        enough = min(P_old.shape[0], P_new.shape[0]) >= self.config.min_cluster_size
        return _Geometry(P_old, P_new, separating_plane(P_old, P_new) if enough else None)

    def _graph_evidence(self, cand: Candidate, geo: _Geometry | None = None) -> str:
        """Tests on the cut itself (Eq. 8, separation): empty string when all pass."""
        cfg = self.config
        if not (cand.ncut <= cfg.ncut_max and cand.lambda2 <= cfg.lambda2_max):
            return "graph_failed"
        geo = geo or self._geometry(cand)
        if min(geo.P_old.shape[0], geo.P_new.shape[0]) < cfg.min_cluster_size:
            return "no_geometry"
        if geo.plane is None:
            return "not_separated"
        return ""

    def _position_evidence(self, cand: Candidate, cam: Array, geo: _Geometry | None = None) -> str:
        """Tests on where the camera is (motion, crossing, view region, doorway): empty string when all pass."""
        cfg = self.config
        geo = geo or self._geometry(cand)
        if geo.plane is None:
            return "not_separated"
        P_old, P_new = geo.P_old, geo.P_new
        n_sep = geo.plane[0]
        cam = self._horizontal(cam)
        track = self._horizontal(np.asarray(self._track_pos, dtype=np.float64))
        steps = np.linalg.norm(np.diff(track, axis=0), axis=1)
        travelled = np.concatenate([[0.0], np.cumsum(steps)])  # metres along the track up to each position
        mode: CrossingEvidence = cfg.crossing_evidence if self._has_widths else "boundary"
        door = self._doorway(travelled) if mode != "boundary" else None
        normal = n_sep
        if cfg.motion_window_m > 0.0:
            # Boundaries are measured along the camera's recent direction of travel: many planes separate two
            # clusters seen from afar (the separating normal can tilt by tens of degrees), but the boundary the
            # camera crosses is the one across its path. The path through a doorway found in the recent travel is
            # the one that crossed it (a turn right after the door no longer matters).
            if door is not None:
                move = passage(track, travelled, door, cfg.motion_window_m)
            else:
                back = np.cumsum(steps[::-1])
                k = int(np.searchsorted(back, cfg.motion_window_m))
                start = track[max(track.shape[0] - 2 - k, 0)]
                move = cam - start
            if float(np.linalg.norm(move)) < 1e-6:
                return "no_motion"
            normal = move / np.linalg.norm(move)
            if float(normal @ n_sep) <= max(0.0, cfg.motion_alignment_min):
                return "not_moving_into_new"
        if mode in ("boundary", "both") or (mode == "either" and door is None):
            reason = self._boundary_crossing(cand, cam, track, normal, P_old, P_new)
            if reason:
                return reason
        if door is not None:
            if mode == "doorway" and not self._cut_at_doorway(
                track[door], normal, P_old, P_new, cfg.cross_margin_m
            ):
                return "cut_not_at_doorway"
            self._entered = int(self._track_frames[door])  # the doorway dates the entry
        elif mode in ("doorway", "both"):
            return "no_doorway"
        return ""

    @staticmethod
    @staticmethod
    def _cut_at_doorway(door: Array, normal: Array, P_old: Array, P_new: Array, margin: float) -> bool:
        """Whether the doorway at ``door`` (floor plan) separates the cut: along the passage direction
        ``normal``, the old cluster's median lies at most ``margin`` beyond the doorway and the new cluster's
        median beyond it.

        A door joins two areas, each on its own side of the wall it is in; a cut whose two sides both lie
        beyond the door (two walls of the room the camera walks into, with a gap between furniture passed for
        a door) is not the door's. The old side is often mostly the wall that holds the door, seen on the
        approach: its landmarks lie on the doorway's line, within the wall's thickness and the few grid cells
        to which the narrowest point is known, so its median may lie up to ``margin`` (``cross_margin_m``,
        what the detector takes as being at a plane) beyond the doorway. Medians: a few landmarks of the next
        room seen through the door from inside the old one, and assigned to it, do not move the old side
        across the door.
        """
        return bool(np.median((P_old - door) @ normal) < margin and np.median((P_new - door) @ normal) > 0.0)

    def _boundary_crossing(
        self, cand: Candidate, cam: Array, track: Array, normal: Array, P_old: Array, P_new: Array
    ) -> str:
        """The landmark boundary test: the camera left the old cluster's region along ``normal``."""
        cfg = self.config
        # The old area's far boundary along the normal: a high quantile of its landmarks' projections (robust
        # to a few mis-triangulated points). The camera has left the old area when it is past that boundary.
        boundary = far_boundary(P_old @ normal, cfg.boundary.extent_quantile, cfg.boundary.extent_gap_m)
        s_cam = float(cam @ normal) - boundary
        if s_cam < cfg.cross_margin_m:
            return "camera_not_past_plane"
        if cfg.boundary.require_left_view_region:
            # Where the old area was seen from: camera positions of the frames in which most matches were old
            # landmarks. Walking across a room does not leave that region (its walls were seen from all over
            # it); going through a door does (the room is not seen from beyond its walls).
            viewed_old = mostly_in(self._track_ids, np.asarray(cand.closed_ids))
            if not np.any(viewed_old):
                return "old_area_not_viewed"  # e.g. landmarks carried from a previous map: no evidence
            # Camera positions are smooth and outlier-free, so the farthest one bounds the region.
            reach = float(np.max(track[viewed_old] @ normal))
            if float(cam @ normal) < reach + cfg.cross_margin_m:
                return "old_area_in_view_region"
        s_track = track @ normal - boundary
        before = np.flatnonzero(s_track <= -cfg.cross_margin_m)
        if before.size == 0:
            return "no_crossing"
        # Dating the entry: the boundary between the areas lies in the gap between the old area's far
        # boundary and the new cluster's near one (a door between a room's last landmarks and a corridor's
        # first); the camera entered the new area where its track last passed the point ``entry_gap_fraction``
        # of the way across that gap (the old boundary itself when the clusters overlap along the motion).
        near_new = float(np.quantile(P_new @ normal, 1.0 - cfg.boundary.extent_quantile)) - boundary
        gate = max(0.0, cfg.boundary.entry_gap_fraction * near_new)
        inside = np.flatnonzero(s_track < gate)
        k_in = int(inside[-1]) + 1 if inside.size else 0
        self._entered = int(self._track_frames[min(k_in, len(self._track_frames) - 1)])
        return ""

    def _doorway(self, travelled: Array) -> int | None:
        """Position in the camera track at which the camera walked through a doorway in the recent travel, or
        None; ``travelled`` is the (n,) metres along the track up to each of its positions.

        A doorway is where the free width of the way (``free_width_m`` of the :class:`~vision_submaps.areas.inputs.AreaInput`) has a narrow
        minimum: in the last ``doorway.window_m`` of travel, the camera at least ``doorway.margin_m`` past
        it, the narrowest width is at most ``doorway.max_width_m`` and the way is wider by the factor
        ``1 + doorway.widening`` somewhere within ``doorway.span_m`` before it and somewhere between it and
        the camera; a narrowest width up to ``doorway.wide_max_width_m`` needs the factor
        ``1 + doorway.wide_widening`` instead (double doors). A corridor keeps its width (no minimum); the
        first metre of a track, where the grid holds only the first views' cone, has no wider way before it.
        Where a side of the way ends in unobserved cells the width is unknown: it is never the narrow minimum,
        and it is wider only by its observed part (the lower bound), since space never seen proves nothing.
        """
        door_cfg = self.config.doorway
        w = np.asarray(self._track_width, dtype=np.float64)
        s = travelled
        if s.size < 3:
            return None
        now = s[-1]
        window = (s >= now - door_cfg.window_m) & (s <= now - door_cfg.margin_m) & np.isfinite(w)
        if not np.any(window):
            return None
        idx = np.flatnonzero(window)
        k = int(idx[np.argmin(w[idx])])
        w_k = float(w[k])
        if w_k <= door_cfg.max_width_m:
            wider = w_k * (1.0 + door_cfg.widening)
        elif w_k <= door_cfg.wide_max_width_m:
            wider = w_k * (1.0 + door_cfg.wide_widening)
        else:
            return None
        before = (s >= s[k] - door_cfg.span_m) & (np.arange(s.size) < k)
        after = np.arange(s.size) > k
        # Unknown widths (NaN) are no evidence; an infinite width (open space beyond the search) is wider; where
        # a side of the way ends in space never observed, only the observed part (the lower bound) counts.
        lower = np.asarray(self._track_lower, dtype=np.float64)
        w_valid = np.where(np.isnan(lower), -np.inf, lower)
        if not (np.any(w_valid[before] >= wider) and np.any(w_valid[after] >= wider)):
            return None
        return k
