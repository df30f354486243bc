"""Covisibility graph: counts, Eq. (3) similarity, node removal and restart."""

from __future__ import annotations

import numpy as np
import pytest

from vision_submaps.areas.covisibility import CovisibilityGraph
from vision_submaps.core.errors import VisionSubmapsError


def _dense(g: CovisibilityGraph) -> dict[tuple[int, int], float]:
    S = g.similarity()
    W = S.W.toarray()
    return {(int(S.ids[i]), int(S.ids[j])): W[i, j] for i in range(len(S)) for j in range(len(S))}


def test_counts_and_covisibility_rate() -> None:
    g = CovisibilityGraph()
    a, b, c = 10**12 + 7, -5, 42  # arbitrary, non-contiguous int64 ids
    g.add_frame(0, np.array([a, b, c]))
    g.add_frame(1, np.array([a, b, b]))  # duplicate ignored
    g.add_frame(2, np.array([a]))
    assert g.counts(a) == 3 and g.counts(b) == 2 and g.counts(c) == 1
    assert g.pair_count(a, b) == 2 and g.pair_count(b, c) == 1 and g.pair_count(a, c) == 1
    W = _dense(g)
    assert W[(a, b)] == pytest.approx(2 / 2)  # a_ab / min(3, 2)
    assert W[(a, c)] == pytest.approx(1 / 1)
    assert W[(b, c)] == pytest.approx(1 / 1)
    assert W[(a, a)] == 0.0
    S = g.similarity()
    assert abs(S.W - S.W.T).max() == 0.0
    assert S.last_seen[list(S.ids).index(a)] == 2


def test_matches_bruteforce_counts_on_random_stream() -> None:
    rng = np.random.default_rng(3)
    ids = rng.choice(10**9, 40, replace=False).astype(np.int64)
    g = CovisibilityGraph(initial_capacity=8)
    n = {int(i): 0 for i in ids}
    a: dict[tuple[int, int], int] = {}
    for f in range(200):
        sel = np.unique(rng.choice(ids, rng.integers(0, 12)))
        g.add_frame(f, sel)
        for i in sel:
            n[int(i)] += 1
        for x in range(sel.size):
            for y in range(x + 1, sel.size):
                key = (int(min(sel[x], sel[y])), int(max(sel[x], sel[y])))
                a[key] = a.get(key, 0) + 1
        if f == 100:
            drop = ids[:5]
            g.remove_nodes(drop)
            for i in drop:
                n.pop(int(i), None)
                n[int(i)] = 0
            a = {
                k: v
                for k, v in a.items()
                if k[0] not in set(drop.tolist()) and k[1] not in set(drop.tolist())
            }
    W = _dense(g)
    for (i, j), v in a.items():
        assert W[(i, j)] == pytest.approx(v / min(n[i], n[j]), abs=1e-12)
    assert g.n_edges == len(a)


def test_restart_keeps_or_resets_counts() -> None:
    g = CovisibilityGraph()
    for f in range(5):
        g.add_frame(f, np.array([1, 2, 3, 4]))
    g.restart(np.array([1, 2, 99]), keep_counts=True)
    assert sorted(g.node_ids().tolist()) == [1, 2, 99]
    assert g.pair_count(1, 2) == 5 and g.counts(1) == 5 and g.counts(99) == 0
    assert g.pair_count(1, 3) == 0
    g.restart(np.array([1, 2]), keep_counts=False)
    assert g.pair_count(1, 2) == 0 and g.counts(1) == 0 and len(g) == 2


def test_rejects_non_integer_ids() -> None:
    g = CovisibilityGraph()
    with pytest.raises(VisionSubmapsError):
        g.add_frame(0, np.array([0.5, 1.5]))
