"""Geometric evidence of the persistent detector: the separating plane, a cluster's far boundary, the passage.

Pure functions of landmark positions and the camera track (metres, any frame), used by
:class:`vision_submaps.areas.persistent.PersistentAreaDetector` for its separation and crossing tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def passage(track: Array, travelled: Array, k: int, length_m: float) -> Array:
    """Displacement of the camera over ``length_m`` of travel centred on track position ``k`` (fewer at the
    track's ends): the direction in which it passed that point. (n, 2 or 3) track and (n,) metres travelled
    up to each position -> (2 or 3,)."""
    s = travelled
    lo = int(np.searchsorted(s, s[k] - 0.5 * length_m, side="left"))
    hi = int(np.searchsorted(s, s[k] + 0.5 * length_m, side="right")) - 1
    # At least one step on either side (steps longer than length_m / 2: low frame rates, fast motion).
    lo, hi = max(min(lo, k - 1), 0), min(max(hi, k + 1), track.shape[0] - 1)
    return np.asarray(track[hi] - track[lo], dtype=np.float64)


def mostly_in(groups: Sequence[NDArray[np.int64]], ids: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Which groups have more than half of their ids in ``ids`` (an empty group has not).

    The groups are the landmark ids matched in each frame of the camera track, which holds thousands of
    frames after a long stay in one area; one membership test over their concatenation keeps the cost linear
    in the number of ids (a few ms for 6000 frames of 50 ids, ``benchmarks/bench_partition.py timing``).

    Args:
        groups: G arrays of ids (any lengths, possibly empty).
        ids: (K,) the ids to test against.

    Returns:
        (G,) bool.
    """
    n = len(groups)
    sizes = np.fromiter(map(len, groups), dtype=np.intp, count=n)
    if not sizes.any():
        return np.zeros(n, dtype=bool)
    hits = np.isin(np.concatenate(groups), ids)
    count = np.bincount(np.repeat(np.arange(n), sizes), weights=hits, minlength=n)
    return (sizes > 0) & (count / np.maximum(sizes, 1) > 0.5)


def far_boundary(s: Array, quantile: float, gap_m: float) -> float:
    """Far boundary of a cluster along a direction: its contiguous bulk's ``quantile`` quantile.

    The projections are scanned upwards from their median; the first gap wider than ``gap_m`` ends the bulk
    (landmarks beyond such a gap are far points the covisibility cut assigned to this cluster because they
    were seen from inside it, e.g. the end of a corridor seen through a door).

    Args:
        s: (n,) projections of the cluster's landmarks, metres (n >= 1).
        quantile: quantile of the bulk taken as its boundary (robust to a few mis-triangulated points).
        gap_m: widest gap inside the bulk, metres (inf: no gap test).
    """
    ss = np.sort(s)
    if math.isfinite(gap_m) and ss.size > 1:
        mid = ss.size // 2
        wide = np.flatnonzero(np.diff(ss[mid:]) > gap_m)
        if wide.size:
            ss = ss[: mid + int(wide[0]) + 1]
    return float(np.quantile(ss, quantile))


def _best_threshold(s: Array, is_new: NDArray[np.bool_]) -> tuple[float, float]:
    """Threshold on projections ``s`` that misclassifies the fewest points; ``(offset, overlap)``."""
    order = np.argsort(s, kind="stable")
    s_sorted, new_sorted = s[order], is_new[order]
    # Threshold after the first k sorted values: errors = new ones among them + old ones after them.
    new_before = np.concatenate([[0], np.cumsum(new_sorted)])
    old_after = np.concatenate([[0], np.cumsum(~new_sorted)])
    old_after = old_after[-1] - old_after
    errors = new_before + old_after
    k = int(np.argmin(errors))
    lo = s_sorted[k - 1] if k > 0 else s_sorted[0] - 1.0
    hi = s_sorted[k] if k < s_sorted.size else s_sorted[-1] + 1.0
    return float(0.5 * (lo + hi)), float(errors[k]) / s.size


def separating_plane(P_old: Array, P_new: Array) -> tuple[Array, float, float] | None:
    """Plane separating two landmark clusters.

    Two normals are tried: Fisher's discriminant direction ``S_w^-1 (mean_new - mean_old)`` (``S_w`` the
    pooled within-cluster covariance, regularised by 1 cm²), which follows the clusters' shapes (e.g. a long
    corridor beside a room), and the difference of the clusters' medians (robust; the only one for clusters
    of fewer than 4 points). The normal whose best threshold misclassifies the fewest landmarks wins (ties:
    Fisher's).

    Args:
        P_old: (a, 3) positions of one cluster, metres.
        P_new: (b, 3) positions of the other, metres.

    Returns:
        ``(normal (3,), offset, overlap)`` with ``normal . x = offset`` the plane, ``normal`` pointing into the
        new cluster, and ``overlap`` the fraction of all landmarks on the wrong side at the threshold that
        minimises it; the plane lies midway between the last landmark projected below that threshold and
        the first above it. None when the medians coincide.
    """
    d = np.median(P_new, axis=0) - np.median(P_old, axis=0)
    if float(np.linalg.norm(d)) < 1e-6:
        return None
    normals = []
    if P_old.shape[0] >= 4 and P_new.shape[0] >= 4:
        Sw = np.cov(P_old.T) * (P_old.shape[0] - 1) + np.cov(P_new.T) * (P_new.shape[0] - 1)
        Sw = Sw / (P_old.shape[0] + P_new.shape[0] - 2) + 1e-4 * np.eye(3)
        fisher = np.linalg.solve(Sw, P_new.mean(axis=0) - P_old.mean(axis=0))
        if np.all(np.isfinite(fisher)) and float(np.linalg.norm(fisher)) > 1e-9:
            normals.append(fisher)
    normals.append(d)
    is_new = np.concatenate([np.zeros(P_old.shape[0], dtype=bool), np.ones(P_new.shape[0], dtype=bool)])
    best: tuple[float, Array, float, float] | None = None
    for v in normals:
        n = v / np.linalg.norm(v)
        offset, overlap = _best_threshold(np.concatenate([P_old @ n, P_new @ n]), is_new)
        if best is None or overlap < best[0]:
            best = (overlap, n, offset, overlap)
    assert best is not None
    return best[1], best[2], best[3]
