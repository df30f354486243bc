"""Baseline map-partitioning methods, with the area detectors' interface, for comparison.

``fixed_size``
    Hierarchical-SLAM style local maps: a new local map is started whenever the active one has gained
    ``fixed_size_landmarks`` landmarks since it began, wherever the robot is. The landmarks of the current
    view are carried into the new map.

``frame_spectral``
    Pose-graph partitioning in the manner of Zivkovic et al. / Blanco et al.: the nodes are the frames of the
    active local map (every ``frame_every``-th frame), the similarity of two frames is the fraction of shared
    landmarks ``|L_i ∩ L_j| / min(|L_i|, |L_j|)``, and the same normalized spectral bisection and Eq. (8)
    thresholds decide. A split is accepted only when it separates the recent frames (those holding the
    current frame) from older ones, and the new side has at least ``frame_min_cluster`` frames; the
    landmarks seen in the new side's frames form the new local map.

Both take the same per-frame :class:`vision_submaps.areas.inputs.AreaInput` as
:class:`vision_submaps.areas.detector.AreaDetector` and return
:class:`vision_submaps.areas.detector.AreaDecision` records.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .config import AreaConfig, BaselineConfig
from .covisibility import CovisibilityGraph
from .detector import AreaDecision
from .inputs import AreaInput
from .spectral import bisect

BASELINES = ("fixed_size", "frame_spectral")


def _empty() -> NDArray[np.int64]:
    return np.zeros(0, dtype=np.int64)


class _BaselineDetector:
    """What both baselines share with the area detectors: the config, the covisibility graph (kept for the
    ``n_graph_nodes`` column and the similarity plot) and the per-frame graph update."""

    name = ""

    def __init__(self, config: AreaConfig | None = None, baseline: BaselineConfig | None = None) -> None:
        self.config = config or AreaConfig()
        self.baseline = baseline or BaselineConfig()
        self.graph = CovisibilityGraph()

    def restart(self, frame: int, landmark_ids: ArrayLike, keep_counts: bool | None = None) -> None:
        """Restart on a new active local map (same signature as :meth:`AreaDetector.restart`)."""
        self.graph.restart(np.asarray(landmark_ids, dtype=np.int64), keep_counts=True)

    def _observe(
        self, frame: int, matched_ids: ArrayLike, removed_ids: ArrayLike | None
    ) -> NDArray[np.int64]:
        """Add the frame to the graph; returns its matched ids, sorted and unique."""
        matched = np.unique(np.asarray(matched_ids, dtype=np.int64))
        if removed_ids is not None:
            self.graph.remove_nodes(np.asarray(removed_ids, dtype=np.int64))
        self.graph.add_frame(frame, matched)
        return matched


class FixedSizeDetector(_BaselineDetector):
    """A new local map every ``fixed_size_landmarks`` landmarks (see the module docstring)."""

    name = "fixed_size"

    def __init__(self, config: AreaConfig | None = None, baseline: BaselineConfig | None = None) -> None:
        super().__init__(config, baseline)
        self._seen: set[int] = set()
        self._gained = 0  # landmarks gained by the active local map
        self._recent: deque[NDArray[np.int64]] = deque(maxlen=self.baseline.view_window)

    def restart(self, frame: int, landmark_ids: ArrayLike, keep_counts: bool | None = None) -> None:
        super().restart(frame, landmark_ids, keep_counts)
        self._seen = set(np.asarray(landmark_ids, dtype=np.int64).tolist())

    def update(self, inp: AreaInput) -> AreaDecision:
        frame = inp.frame
        matched = self._observe(frame, inp.matched_ids, inp.removed_ids)
        ids = np.asarray(inp.map_ids, dtype=np.int64)
        self._recent.append(matched)
        gained = sum(1 for i in ids.tolist() if i not in self._seen)
        self._seen.update(ids.tolist())
        self._gained += gained
        n = len(self.graph)
        if self._gained < self.baseline.fixed_size_landmarks:
            return AreaDecision(frame, n, math.nan, math.nan, False, _empty(), _empty(), "below_size")
        view = np.unique(np.concatenate(list(self._recent))) if self._recent else _empty()
        new_ids = np.intersect1d(view, ids)
        closed = np.setdiff1d(ids, new_ids)
        self._gained = 0
        self.restart(frame, new_ids)
        return AreaDecision(frame, n, math.nan, math.nan, True, new_ids, closed, "size_reached")


class FrameSpectralDetector(_BaselineDetector):
    """Spectral bisection of the frame graph (see the module docstring)."""

    name = "frame_spectral"

    def __init__(self, config: AreaConfig | None = None, baseline: BaselineConfig | None = None) -> None:
        super().__init__(config, baseline)
        self._frames: deque[tuple[int, NDArray[np.int64]]] = deque(maxlen=self.baseline.frame_max_nodes)
        self._count = 0

    def restart(self, frame: int, landmark_ids: ArrayLike, keep_counts: bool | None = None) -> None:
        super().restart(frame, landmark_ids, keep_counts)
        self._frames.clear()

    def _similarity(self) -> sp.csr_matrix:
        """Shared-landmark rates between frame nodes: |L_i ∩ L_j| / min(|L_i|, |L_j|)."""
        all_ids = np.unique(np.concatenate([ids for _, ids in self._frames])) if self._frames else _empty()
        rows, cols = [], []
        for k, (_, ids) in enumerate(self._frames):
            rows.append(np.full(len(ids), k))
            cols.append(np.searchsorted(all_ids, ids))
        n = len(self._frames)
        if not n or not len(all_ids):
            return sp.csr_matrix((n, n))
        M = sp.csr_matrix(
            (np.ones(sum(len(r) for r in rows)), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n, len(all_ids)),
        )
        shared = (M @ M.T).toarray()
        size = np.diag(shared).copy()
        denom = np.minimum.outer(size, size)
        W = np.divide(shared, denom, out=np.zeros_like(shared), where=denom > 0)
        np.fill_diagonal(W, 0.0)
        return sp.csr_matrix(W)

    def update(self, inp: AreaInput) -> AreaDecision:
        cfg, b = self.config, self.baseline
        frame = inp.frame
        matched = self._observe(frame, inp.matched_ids, inp.removed_ids)
        ids = np.asarray(inp.map_ids, dtype=np.int64)
        self._count += 1
        if self._count % b.frame_every == 0 and len(matched):
            self._frames.append((frame, matched))
        n = len(self._frames)
        if n < 2 * b.frame_min_cluster:
            return AreaDecision(frame, n, math.nan, math.nan, False, _empty(), _empty(), "small_graph")
        W = self._similarity()
        spec = replace(cfg.spectral, min_cluster_size=b.frame_min_cluster)
        bis = bisect(W, spec, check=False)
        if not bis.split:
            return AreaDecision(frame, n, bis.ncut, bis.lambda2, False, _empty(), _empty(), "no_bisection")
        labels = np.asarray(bis.labels)
        new_side = labels[-1]
        if new_side < 0 or not (bis.ncut <= cfg.ncut_max and bis.lambda2 <= cfg.lambda2_max):
            return AreaDecision(frame, n, bis.ncut, bis.lambda2, False, _empty(), _empty(), "eq8")
        # The new side must be the recent frames: one contiguous run ending at the current frame.
        first_new = int(np.argmax(labels == new_side))
        if np.any(labels[first_new:] != new_side):
            return AreaDecision(frame, n, bis.ncut, bis.lambda2, False, _empty(), _empty(), "not_temporal")
        new_ids = np.intersect1d(
            np.unique(np.concatenate([f[1] for f in list(self._frames)[first_new:]])), ids
        )
        closed = np.setdiff1d(ids, new_ids)
        self.restart(frame, new_ids)
        return AreaDecision(frame, n, bis.ncut, bis.lambda2, True, new_ids, closed, "frame_split")


def make_baseline(
    name: str, config: AreaConfig, baseline: BaselineConfig
) -> FixedSizeDetector | FrameSpectralDetector:
    """The baseline detector called ``name`` (one of :data:`BASELINES`)."""
    if name == "fixed_size":
        return FixedSizeDetector(config, baseline)
    return FrameSpectralDetector(config, baseline)
