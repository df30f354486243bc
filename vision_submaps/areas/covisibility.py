"""The covisibility graph over the landmarks of the active local map (paper Sec. III-A, Eq. (3)).

Every landmark of the active local map is a node. For each node the graph counts ``n_i``, the number of
frames in which the landmark was matched, and for each pair ``a_ij``, the number of frames in which both
were matched together. The similarity used by the spectral partition is the covisibility rate

    W_ij = CR_ij = a_ij / min(n_i, n_j)                                      (Eq. 3)

which lies in [0, 1]. The diagonal is zero (a landmark is not its own neighbour), so a node's degree is
``d_i = sum_{j != i} W_ij`` (Eq. 1).

Storage is sparse: nodes live in integer slots (a free list reuses the slots of removed landmarks) and the
pair counts are two parallel arrays, a sorted ``int64`` key ``slot_i << 32 | slot_j`` (``slot_i < slot_j``)
and its count. A frame with ``m`` matched landmarks costs ``O(m^2 log m + E)`` (merging the frame's pairs
into the sorted key array, ``E`` = number of edges), and :meth:`CovisibilityGraph.similarity` builds a CSR
matrix on demand in ``O(E)``. Nothing depends on the length of the stream: the cost only depends on the
size of the active local map, which the caller keeps bounded (landmarks of closed maps are removed with
:meth:`CovisibilityGraph.restart`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from vision_submaps.core.errors import VisionSubmapsError

logger = logging.getLogger(__name__)

_SLOT_BITS = 32
_SLOT_MASK = np.int64((1 << _SLOT_BITS) - 1)


def _as_ids(ids: ArrayLike, what: str) -> NDArray[np.int64]:
    """Landmark ids as a unique, sorted int64 vector; raises InputError on non-integer input."""
    arr = np.asarray(ids)
    if arr.size == 0:
        return np.zeros((0,), dtype=np.int64)
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise VisionSubmapsError(
            f"{what}: expected a 1-D integer array of landmark ids, got shape {arr.shape} {arr.dtype}"
        )
    return np.unique(arr.astype(np.int64))


@dataclass(frozen=True)
class SimilarityMatrix:
    """The covisibility similarity of the current graph (Eq. 3), ready for the spectral partition.

    Attributes:
        ids: (N,) int64, landmark id of each row/column (the graph's internal node order, not sorted).
        W: (N, N) scipy.sparse CSR float64, symmetric, zero diagonal, ``W_ij = a_ij / min(n_i, n_j)``.
        n_obs: (N,) int64, number of frames in which each landmark was matched (``n_i``).
        last_seen: (N,) int64, last frame index in which each landmark was matched (-1 if never).
    """

    ids: NDArray[np.int64]
    W: sp.csr_matrix
    n_obs: NDArray[np.int64]
    last_seen: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.ids.shape[0])


class CovisibilityGraph:
    """Incremental covisibility graph of the active local map (paper Sec. III-A).

    Landmark ids are arbitrary int64 values (not contiguous). A node is created the first time its landmark is
    matched (or with :meth:`add_nodes`) and lives until :meth:`remove_nodes` or :meth:`restart` drops it.
    """

    def __init__(self, initial_capacity: int = 256) -> None:
        self._capacity = max(int(initial_capacity), 8)
        self._slot_of: dict[int, int] = {}
        self._id_of_slot = np.full(self._capacity, -1, dtype=np.int64)
        self._alive = np.zeros(self._capacity, dtype=bool)
        self._n = np.zeros(self._capacity, dtype=np.int64)
        self._last_seen = np.full(self._capacity, -1, dtype=np.int64)
        self._free: list[int] = []
        self._next_slot = 0
        self._keys = np.zeros((0,), dtype=np.int64)
        self._counts = np.zeros((0,), dtype=np.int64)
        self.n_frames = 0  #: number of frames added since the last restart

    # ------------------------------------------------------------------ nodes
    def __len__(self) -> int:
        return len(self._slot_of)

    def __contains__(self, landmark_id: object) -> bool:
        return int(landmark_id) in self._slot_of  # type: ignore[call-overload]

    @property
    def n_edges(self) -> int:
        """Number of landmark pairs seen together at least once."""
        return int(self._keys.shape[0])

    def node_ids(self) -> NDArray[np.int64]:
        """(N,) int64 ids of the graph's nodes, sorted ascending."""
        return np.sort(np.fromiter(self._slot_of.keys(), dtype=np.int64, count=len(self._slot_of)))

    def _grow(self, needed: int) -> None:
        new_cap = self._capacity
        while new_cap < needed:
            new_cap *= 2
        if new_cap == self._capacity:
            return
        if new_cap >= (1 << (_SLOT_BITS - 1)):
            raise VisionSubmapsError(f"covisibility graph too large ({new_cap} slots)")
        pad = new_cap - self._capacity
        self._id_of_slot = np.concatenate([self._id_of_slot, np.full(pad, -1, dtype=np.int64)])
        self._alive = np.concatenate([self._alive, np.zeros(pad, dtype=bool)])
        self._n = np.concatenate([self._n, np.zeros(pad, dtype=np.int64)])
        self._last_seen = np.concatenate([self._last_seen, np.full(pad, -1, dtype=np.int64)])
        self._capacity = new_cap

    def _slots(self, ids: NDArray[np.int64], create: bool) -> NDArray[np.int64]:
        """Slots of ``ids`` (unique); new nodes are created when ``create``, else missing ids give -1."""
        out = np.empty(ids.shape[0], dtype=np.int64)
        for k, lid in enumerate(ids.tolist()):
            slot = self._slot_of.get(lid)
            if slot is None:
                if not create:
                    out[k] = -1
                    continue
                if self._free:
                    slot = self._free.pop()
                else:
                    slot = self._next_slot
                    self._next_slot += 1
                    self._grow(self._next_slot)
                self._slot_of[lid] = slot
                self._id_of_slot[slot] = lid
                self._alive[slot] = True
                self._n[slot] = 0
                self._last_seen[slot] = -1
            out[k] = slot
        return out

    def add_nodes(self, ids: ArrayLike) -> None:
        """Add landmarks as nodes without observations (``n_i = 0``, no edges); existing ids are kept."""
        self._slots(_as_ids(ids, "ids"), create=True)

    def remove_nodes(self, ids: ArrayLike) -> None:
        """Remove landmarks and all their edges; unknown ids are ignored. Cost ``O(E)``."""
        slots = self._slots(_as_ids(ids, "ids"), create=False)
        slots = slots[slots >= 0]
        if slots.size == 0:
            return
        dead = np.zeros(self._capacity, dtype=bool)
        dead[slots] = True
        if self._keys.size:
            keep = ~(dead[self._keys >> _SLOT_BITS] | dead[self._keys & _SLOT_MASK])
            self._keys = self._keys[keep]
            self._counts = self._counts[keep]
        for slot in slots.tolist():
            del self._slot_of[int(self._id_of_slot[slot])]
            self._id_of_slot[slot] = -1
            self._alive[slot] = False
            self._n[slot] = 0
            self._last_seen[slot] = -1
            self._free.append(slot)

    def restart(self, keep_ids: ArrayLike, keep_counts: bool = True) -> None:
        """Restart the graph on a subset of its nodes (after a split, or when re-entering a local map).

        Args:
            keep_ids: ids of the landmarks that stay (the new local map); other nodes are removed. Ids not in
                the graph are added as nodes with no observations.
            keep_counts: keep ``n_i`` and ``a_ij`` among the kept landmarks (True) or reset them to zero (False).
        """
        keep = _as_ids(keep_ids, "keep_ids")
        current = self.node_ids()
        self.remove_nodes(np.setdiff1d(current, keep, assume_unique=True))
        self.add_nodes(keep)
        if not keep_counts:
            self._keys = np.zeros((0,), dtype=np.int64)
            self._counts = np.zeros((0,), dtype=np.int64)
            self._n[:] = 0
        self.n_frames = 0

    # ---------------------------------------------------------- observations
    def add_frame(self, frame: int, matched_ids: ArrayLike) -> None:
        """Count one frame's matched landmarks: ``n_i += 1`` for each, ``a_ij += 1`` for each pair.

        Args:
            frame: frame index (stored as the landmarks' last-seen frame).
            matched_ids: (m,) int64 ids of the landmarks matched in this frame (duplicates are ignored).
        """
        ids = _as_ids(matched_ids, "matched_ids")
        self.n_frames += 1
        if ids.size == 0:
            return
        slots = np.sort(self._slots(ids, create=True))
        self._n[slots] += 1
        self._last_seen[slots] = int(frame)
        m = slots.shape[0]
        if m < 2:
            return
        iu, ju = np.triu_indices(m, k=1)
        # slots is sorted, so slots[iu] < slots[ju] and the keys of this frame come out sorted and unique.
        new_keys = (slots[iu] << _SLOT_BITS) | slots[ju]
        if self._keys.size == 0:
            self._keys = new_keys
            self._counts = np.ones(new_keys.shape[0], dtype=np.int64)
            return
        pos = np.searchsorted(self._keys, new_keys)
        pos_c = np.minimum(pos, self._keys.shape[0] - 1)
        found = self._keys[pos_c] == new_keys
        self._counts[pos_c[found]] += 1
        missing = ~found
        if np.any(missing):
            self._keys = np.insert(self._keys, pos[missing], new_keys[missing])
            self._counts = np.insert(self._counts, pos[missing], 1)

    # ---------------------------------------------------------------- output
    def counts(self, landmark_id: int) -> int:
        """``n_i`` of one landmark (0 for an unknown id)."""
        slot = self._slot_of.get(int(landmark_id))
        return 0 if slot is None else int(self._n[slot])

    def pair_count(self, id_i: int, id_j: int) -> int:
        """``a_ij`` of one landmark pair (0 if unknown or never seen together)."""
        si, sj = self._slot_of.get(int(id_i)), self._slot_of.get(int(id_j))
        if si is None or sj is None or si == sj:
            return 0
        key = (min(si, sj) << _SLOT_BITS) | max(si, sj)
        pos = int(np.searchsorted(self._keys, key))
        if pos < self._keys.shape[0] and self._keys[pos] == key:
            return int(self._counts[pos])
        return 0

    def similarity(self) -> SimilarityMatrix:
        """The similarity matrix ``W`` (Eq. 3) over all nodes.

        Rows follow the graph's internal node order (ascending slot), which keeps landmarks first seen
        together close to each other; ``ids`` gives the landmark of each row. Cost ``O(E)`` (no sorting).
        """
        slots = np.flatnonzero(self._alive[: self._next_slot])
        N = slots.shape[0]
        ids = self._id_of_slot[slots].copy()
        row_of_slot = np.full(self._capacity, -1, dtype=np.int64)
        row_of_slot[slots] = np.arange(N)
        si = self._keys >> _SLOT_BITS
        sj = self._keys & _SLOT_MASK
        denom = np.minimum(self._n[si], self._n[sj]).astype(np.float64)
        # a_ij <= min(n_i, n_j) by construction, and a_ij >= 1 implies both counts >= 1.
        w = self._counts.astype(np.float64) / np.maximum(denom, 1.0)
        # Keys are sorted by (slot_i, slot_j) and row_of_slot is increasing, so the upper triangle comes out
        # in CSR order: build it directly and add its transpose.
        rows = row_of_slot[si]
        indptr = np.zeros(N + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=N), out=indptr[1:])
        upper = sp.csr_matrix((w, row_of_slot[sj], indptr), shape=(N, N))
        W = (upper + upper.T.tocsr()).tocsr()
        return SimilarityMatrix(
            ids=ids, W=W, n_obs=self._n[slots].copy(), last_seen=self._last_seen[slots].copy()
        )
