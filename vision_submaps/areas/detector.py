"""New-area detection: validate the spectral bisection of the covisibility graph (paper Sec. III-C).

Every ``partition_every`` frames the covisibility graph of the active local map (Eq. 3) is split in two by
normalized spectral clustering (:mod:`vision_submaps.areas.spectral`). A detector then decides whether the split
marks the robot's entry into a new area. Two detectors are registered
(:func:`vision_submaps.areas.registry.make_area_detector`):

``paper`` (:class:`PaperAreaDetector`, here)
    Exactly Eq. (8): the split is accepted when ``Ncut <= ncut_max`` and ``λ2 <= lambda2_max`` (0.3 and
    0.25), with only the guards the maths needs (a minimum graph size, a minimum cluster size).

``persistent`` (also registered as ``default``; :mod:`vision_submaps.areas.persistent`)
    The spectral bisection and Eq. (8) stay at the core; a split must also be supported by evidence that a
    camera has *moved into* the new cluster's region (view dominance, geometric separation, crossing of the
    old area's boundary, a doorway in the free width of the way, persistence).

This module holds what both share (:class:`AreaDetector`): the graph, the camera track, the bisection and
its candidates, and what a split does to the graph.

Candidates (recursion levels) and isolated nodes: level 0 is the bisection of the whole graph without its
excluded nodes; each further level bisects the current view's side again. Isolated nodes and tiny
components (label -1, see :mod:`vision_submaps.areas.spectral`) never decide a level's view side. Of one
partition's candidates, the deepest whose cut passes the graph tests (Eq. 8, view dominance, separation) is
the one the camera tests, the persistence and the split use: level 0 often cuts the old room itself in two
(one half together with the next corridor), and walking past the first half is not leaving the room; the
deepest valid cut separates the area the camera is in from everything else, so the room is closed whole.

After an accepted split the cluster holding the current view becomes the new local map and the other one is
closed. Nodes excluded from the bisection (zero degree or tiny components, label -1) go with the new map
when they were matched within the view window, else with the closed one. The graph restarts on the new
map's landmarks and, by default (``keep_counts=True``), keeps their ``n_i`` and ``a_ij``: those counts are
true co-observation statistics of landmarks that stay in the map, and keeping them means the next split is
judged on the map's whole history instead of only on the frames after the transition. Set
``keep_counts=False`` to start the new map's statistics from zero.

Revisits are recognised outside the detector (:class:`vision_submaps.areas.topology.TopologicalMap`, from the
descriptors of the current view); when the caller re-enters a closed map it calls :meth:`AreaDetector.restart`
with that map's landmarks: the graph keeps the counts of those still in it, adds the others as nodes without
observations, and the camera track and validation state start afresh.

Inputs are :class:`vision_submaps.areas.inputs.AreaInput` records of plain arrays (no other stage is imported);
outputs are :class:`AreaDecision` records.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vision_submaps.core.errors import VisionSubmapsError

from .config import MAX_GRAPH_NODES, MAX_TRACK_FRAMES, AreaConfig
from .covisibility import CovisibilityGraph, SimilarityMatrix
from .inputs import AreaInput
from .spectral import Bisection, bisect, ncut_value

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AreaDecision:
    """The outcome of one frame of new-area detection.

    Attributes:
        frame: frame index.
        n_nodes: landmarks in the covisibility graph at this frame (before a split restarts it).
        ncut: Ncut of this frame's bisection (Eqs. 4-6); NaN when no partition ran or none was possible.
        lambda2: second generalized eigenvalue (Eq. 2); NaN when not computed.
        split: True when a new area was detected at this frame.
        new_map_ids: (k,) int64 landmarks that form the new local map (empty unless ``split``).
        closed_map_ids: (c,) int64 landmarks of the closed local map (empty unless ``split``).
        reason: why the split was accepted or rejected (short, machine-greppable words).
        entered_frame: for a split, the frame at which the camera entered the new area as the detector
            estimates it (the persistent detector: the first frame of the camera track past the old area's
            boundary, which the split's evidence needed to persist beyond); ``frame`` when not estimated,
            -1 when there is no split.
    """

    frame: int
    n_nodes: int
    ncut: float
    lambda2: float
    split: bool
    new_map_ids: NDArray[np.int64]
    closed_map_ids: NDArray[np.int64]
    reason: str
    entered_frame: int = -1


@dataclass(frozen=True)
class Candidate:
    """A bisection with its sides resolved into old/new clusters and their geometry (for validation).

    Attributes:
        frame: frame index.
        bisection: the spectral result over ``sim`` rows.
        sim: the similarity matrix the bisection ran on.
        new_side: 0 or 1, the side holding most of the current view.
        view_fraction_new: fraction of the current view's landmarks (with a side) on the new side.
        new_ids: (k,) int64, landmarks of the new map (new side plus recently matched excluded nodes).
        closed_ids: (c,) int64, the others.
        points_old: (a, 3) world positions of the old side's landmarks with a known position, metres.
        points_new: (b, 3) the same for the new side.
        ncut: Ncut of the split new cluster | rest on the whole graph (Eqs. 4-6).
        lambda2: second eigenvalue of the (sub)graph whose bisection produced the new cluster (Eq. 2).
        level: 0 for the bisection of the whole graph, k for the k-th recursive bisection of the view's side.
    """

    frame: int
    bisection: Bisection
    sim: SimilarityMatrix
    new_side: int
    view_fraction_new: float
    new_ids: NDArray[np.int64]
    closed_ids: NDArray[np.int64]
    points_old: Array
    points_new: Array
    ncut: float
    lambda2: float
    level: int


def _empty_ids() -> NDArray[np.int64]:
    return np.zeros((0,), dtype=np.int64)


class AreaDetector(ABC):
    """Covisibility graph + spectral bisection + a validation rule (implemented by subclasses).

    Call :meth:`update` once per frame, in frame order. When the pipeline switches the active local map by
    itself (re-entering a closed map), call :meth:`restart` with the landmarks of the map now active.
    """

    name: ClassVar[str] = ""

    def __init__(self, config: AreaConfig | None = None) -> None:
        self.config = config or AreaConfig()
        self._spectral = replace(self.config.spectral, min_cluster_size=self.config.min_cluster_size)
        self.graph = CovisibilityGraph()
        self._recent: deque[NDArray[np.int64]] = deque(maxlen=self.config.view_window)
        self._track_frames: deque[int] = deque(maxlen=MAX_TRACK_FRAMES)
        self._track_pos: deque[Array] = deque(maxlen=MAX_TRACK_FRAMES)
        self._track_ids: deque[NDArray[np.int64]] = deque(maxlen=MAX_TRACK_FRAMES)
        self._track_width: deque[float] = deque(maxlen=MAX_TRACK_FRAMES)
        self._track_lower: deque[float] = deque(maxlen=MAX_TRACK_FRAMES)  # its lower bounds
        self._has_widths = False  # a finite free width was given once: the doorway test has evidence
        self._last_fiedler: dict[int, float] = {}
        self._frames_since_partition = 0
        self._down_sum = np.zeros(3)
        self._reset_validation()

    # ------------------------------------------------------------------------------------------ public
    def restart(self, frame: int, landmark_ids: ArrayLike, keep_counts: bool | None = None) -> None:
        """Restart on a new active local map: the graph keeps only ``landmark_ids`` and validation resets.

        Args:
            frame: frame index of the switch.
            landmark_ids: (k,) int64 landmarks of the local map now active.
            keep_counts: keep the counts of the kept landmarks; None uses ``config.keep_counts``.
        """
        keep = self.config.keep_counts if keep_counts is None else keep_counts
        self.graph.restart(np.asarray(landmark_ids, dtype=np.int64), keep_counts=keep)
        self._track_frames.clear()
        self._track_pos.clear()
        self._track_ids.clear()
        self._track_width.clear()
        self._track_lower.clear()
        self._last_fiedler.clear()
        self._reset_validation()
        logger.debug("frame %d: covisibility graph restarted on %d landmarks", frame, len(self.graph))

    def update(self, inp: AreaInput) -> AreaDecision:
        """Add one frame and decide whether the robot entered a new area.

        Args:
            inp: the frame's :class:`~vision_submaps.areas.inputs.AreaInput` (ids, landmark positions, camera
                centre; optional removed landmarks, camera down axis and free width of the way).

        Returns:
            The frame's :class:`AreaDecision`.
        """
        frame = inp.frame
        matched, ids_m, pts_m, cam = self._checked_inputs(inp)
        width = self._record(
            frame, matched, cam, inp.removed_ids, inp.cam_down_world, inp.free_width_m, inp.free_width_lower_m
        )
        n_nodes = len(self.graph)
        self._frames_since_partition += 1
        if self._frames_since_partition < self.config.partition_every:
            return AreaDecision(
                frame, n_nodes, math.nan, math.nan, False, _empty_ids(), _empty_ids(), "skipped"
            )
        self._frames_since_partition = 0
        return self._partition(frame, matched, ids_m, pts_m, cam, width)

    # ------------------------------------------------------------------------------------- internals
    @staticmethod
    def _checked_inputs(inp: AreaInput) -> tuple[NDArray[np.int64], NDArray[np.int64], Array, Array]:
        """:meth:`update`'s arrays as ``(matched (unique), map ids, map points, camera centre)``, checked."""
        frame = inp.frame
        matched = np.unique(np.asarray(inp.matched_ids, dtype=np.int64).reshape(-1))
        ids_m = np.asarray(inp.map_ids, dtype=np.int64).reshape(-1)
        pts_m = np.asarray(inp.map_points_world, dtype=np.float64)
        cam = np.asarray(inp.cam_position_world, dtype=np.float64).reshape(-1)
        if pts_m.shape != (ids_m.shape[0], 3):
            raise VisionSubmapsError(
                f"frame {frame}: map_points_world must be ({ids_m.shape[0]}, 3), got {pts_m.shape}"
            )
        if cam.shape != (3,) or not np.all(np.isfinite(cam)):
            raise VisionSubmapsError(f"frame {frame}: cam_position_world must be a finite 3-vector")
        return matched, ids_m, pts_m, cam

    def _record(
        self,
        frame: int,
        matched: NDArray[np.int64],
        cam: Array,
        removed_ids: ArrayLike | None,
        cam_down_world: ArrayLike | None,
        free_width_m: float | None,
        free_width_lower_m: float | None = None,
    ) -> float:
        """Add the frame to the graph, the current view, the vertical and the camera track; its free width."""
        if removed_ids is not None:
            self.graph.remove_nodes(np.asarray(removed_ids, dtype=np.int64))
        if cam_down_world is not None:
            down = np.asarray(cam_down_world, dtype=np.float64).reshape(-1)
            if down.shape == (3,) and np.all(np.isfinite(down)) and float(np.linalg.norm(down)) > 0.0:
                self._down_sum += down / np.linalg.norm(down)
        self.graph.add_frame(frame, matched)
        self._recent.append(matched)
        width = math.nan if free_width_m is None else float(free_width_m)
        lower = width if free_width_lower_m is None else float(free_width_lower_m)
        self._append_track(frame, cam, matched, width, lower)
        # With three states, free space that is measured (even unbounded, or not known here) makes the doorway
        # test apply: missing evidence is no doorway, never a fallback to the landmark tests alone.
        if math.isfinite(width) or (free_width_m is not None and self.config.freespace.three_state):
            self._has_widths = True
        return width

    def _append_track(
        self, frame: int, cam: Array, matched: NDArray[np.int64], width: float, lower: float | None = None
    ) -> None:
        """One position of the camera track: frame, camera centre, matched landmarks, free width and its lower
        bound (the width itself when None)."""
        self._track_frames.append(int(frame))
        self._track_pos.append(cam.copy())
        self._track_ids.append(matched)
        self._track_width.append(width)
        self._track_lower.append(width if lower is None else lower)

    def _partition(
        self,
        frame: int,
        matched: NDArray[np.int64],
        ids_m: NDArray[np.int64],
        pts_m: Array,
        cam: Array,
        width: float,
    ) -> AreaDecision:
        """Bisect the graph and let the validation rule decide; on a split, restart on the new map."""
        order = np.argsort(ids_m, kind="stable")
        ids_sorted = ids_m[order]
        self._prune(ids_sorted, frame)
        n_nodes = len(self.graph)
        if n_nodes < self.config.min_graph_nodes:
            return AreaDecision(
                frame, n_nodes, math.nan, math.nan, False, _empty_ids(), _empty_ids(), "small_graph"
            )
        sim = self.graph.similarity()
        bis = self._bisect(sim)
        if not bis.split:
            self._on_no_candidate()
            return AreaDecision(
                frame, n_nodes, bis.ncut, bis.lambda2, False, _empty_ids(), _empty_ids(), "no_bisection"
            )
        accept, reason, cand = self._decide(self._candidates(frame, sim, bis, ids_sorted, pts_m[order]), cam)
        if not accept or cand is None:
            return AreaDecision(
                frame, n_nodes, bis.ncut, bis.lambda2, False, _empty_ids(), _empty_ids(), reason
            )
        return self._split(frame, n_nodes, cand, reason, matched, cam, width)

    def _bisect(self, sim: SimilarityMatrix) -> Bisection:
        """The bisection of the whole graph, started from the previous partition's Fiedler vector."""
        v0 = np.array([self._last_fiedler.get(int(i), 0.0) for i in sim.ids]) if self._last_fiedler else None
        bis = bisect(sim.W, self._spectral, v0=v0, check=False)
        if np.any(bis.fiedler != 0.0):
            self._last_fiedler = dict(zip(sim.ids.tolist(), bis.fiedler.tolist(), strict=True))
        return bis

    def _split(
        self,
        frame: int,
        n_nodes: int,
        cand: Candidate,
        reason: str,
        matched: NDArray[np.int64],
        cam: Array,
        width: float,
    ) -> AreaDecision:
        """Accept ``cand``: the graph restarts on the new map, whose track begins with this frame."""
        logger.info(
            "frame %d: new area (Ncut %.3f, lambda2 %.4f, level %d, %d landmarks carried, %d closed)",
            frame,
            cand.ncut,
            cand.lambda2,
            cand.level,
            cand.new_ids.size,
            cand.closed_ids.size,
        )
        entered = self._entered_frame(frame)
        lower = self._track_lower[-1] if self._track_lower else None
        self.restart(frame, cand.new_ids)
        self._append_track(frame, cam, matched, width, lower)
        return AreaDecision(
            frame,
            n_nodes,
            cand.ncut,
            cand.lambda2,
            True,
            cand.new_ids,
            cand.closed_ids,
            reason,
            entered_frame=entered,
        )

    def _prune(self, ids_sorted: NDArray[np.int64], frame: int) -> None:
        """Drop graph nodes that left the map, and the least recently seen beyond :data:`~vision_submaps.areas.config.MAX_GRAPH_NODES`."""
        nodes = self.graph.node_ids()
        if ids_sorted.size:
            pos = np.clip(np.searchsorted(ids_sorted, nodes), 0, ids_sorted.size - 1)
            gone = nodes[ids_sorted[pos] != nodes]
        else:
            gone = nodes
        if gone.size:
            self.graph.remove_nodes(gone)
        excess = len(self.graph) - MAX_GRAPH_NODES
        if excess > 0:
            sim = self.graph.similarity()
            oldest = sim.ids[np.argsort(sim.last_seen, kind="stable")[:excess]]
            self.graph.remove_nodes(oldest)
            logger.debug("frame %d: dropped %d least recently seen graph nodes", frame, excess)

    def _candidates(
        self,
        frame: int,
        sim: SimilarityMatrix,
        bis: Bisection,
        ids_sorted: NDArray[np.int64],
        pts_sorted: Array,
    ) -> Iterator[Candidate]:
        """Candidate splits, from the whole graph's bisection down the recursive bisections of the view's side.

        Level 0 is the bisection of the whole graph. While ``level < max_depth`` and the current view's side
        is large enough, that side is bisected again and its own view side becomes the next candidate's new
        cluster (against all the other nodes). The paper detector uses level 0 only (``max_depth`` 1).
        """
        cfg = self.config
        view = np.unique(np.concatenate(list(self._recent))) if self._recent else _empty_ids()
        in_view = np.isin(sim.ids, view)
        pos = np.clip(np.searchsorted(ids_sorted, sim.ids), 0, max(ids_sorted.size - 1, 0))
        known = ids_sorted[pos] == sim.ids if ids_sorted.size else np.zeros(sim.ids.size, dtype=bool)
        pts = np.full((sim.ids.size, 3), np.nan)
        pts[known] = pts_sorted[pos[known]]
        recent_excluded = (bis.labels < 0) & (sim.last_seen > frame - cfg.view_window)
        members = np.flatnonzero(bis.labels >= 0)  # nodes of the (sub)graph bisected at this level
        sub = bis
        labels_full = bis.labels.astype(np.int8)
        depth = self._max_depth()
        for level in range(depth):
            if level > 0:
                if members.size < 2 * cfg.min_cluster_size:
                    return
                Wsub = sim.W[members][:, members]
                sub = bisect(Wsub, self._spectral, check=False)
                if not sub.split:
                    return
            # Labels of this level's members (level 0: the whole bisection minus its excluded nodes).
            sub_labels = sub.labels[members] if level == 0 else sub.labels
            n0 = int(np.sum(in_view[members] & (sub_labels == 0)))
            n1 = int(np.sum(in_view[members] & (sub_labels == 1)))
            new_side = 1 if n1 > n0 else 0
            if level > 0:
                # New cluster: the view side of this sub-bisection; old: every other node of the graph.
                labels_full = np.where(bis.labels >= 0, 0, -1).astype(np.int8)
                labels_full[members[sub_labels == new_side]] = 1
                ncut, _, _, _ = ncut_value(sim.W, labels_full, check=False)
                new_lab = 1
            else:
                ncut = bis.ncut
                new_lab = new_side
            in_new = labels_full == new_lab
            in_old = (labels_full >= 0) & ~in_new
            v_new = int(np.sum(in_view & in_new))
            v_old = int(np.sum(in_view & in_old))
            frac = v_new / (v_new + v_old) if v_new + v_old > 0 else 0.0
            new_mask = in_new | recent_excluded
            yield Candidate(
                frame=frame,
                bisection=sub,
                sim=sim,
                new_side=new_lab,
                view_fraction_new=frac,
                new_ids=sim.ids[new_mask],
                closed_ids=sim.ids[~new_mask],
                points_old=pts[known & in_old],
                points_new=pts[known & in_new],
                ncut=float(ncut),
                lambda2=float(sub.lambda2),
                level=level,
            )
            members = members[sub_labels == new_side]

    def _max_depth(self) -> int:
        return 1

    def _entered_frame(self, frame: int) -> int:
        """Frame at which the camera entered the new area of the split accepted at ``frame``."""
        return frame

    def _horizontal(self, P: Array) -> Array:
        """Points (or vectors) with their vertical component removed; unchanged while no vertical is known."""
        norm = float(np.linalg.norm(self._down_sum))
        if norm < 1e-9:
            return P
        u = self._down_sum / norm
        return P - np.outer(P.reshape(-1, 3) @ u, u).reshape(P.shape)

    def _reset_validation(self) -> None:
        """Forget validation state (after a split or restart)."""
        return None

    def _on_no_candidate(self) -> None:
        """Called when a partition produced no admissible bisection."""
        return None

    def _eq8(self, cand: Candidate) -> bool:
        return bool(cand.ncut <= self.config.ncut_max and cand.lambda2 <= self.config.lambda2_max)

    @abstractmethod
    def _decide(self, candidates: Iterator[Candidate], cam: Array) -> tuple[bool, str, Candidate | None]:
        """Whether one of this partition's candidates is a new area: ``(accept, reason, candidate)``."""


class PaperAreaDetector(AreaDetector):
    """The paper's rule, Eq. (8): accept when ``Ncut <= ncut_max`` and ``λ2 <= lambda2_max``."""

    name = "paper"

    def _decide(self, candidates: Iterator[Candidate], cam: Array) -> tuple[bool, str, Candidate | None]:
        cand = next(candidates, None)
        if cand is not None and self._eq8(cand):
            return True, "eq8", cand
        return False, "eq8_failed", cand
