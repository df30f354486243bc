"""Scoring of the landmark partition: do the local maps group the landmarks as the true areas do?

Each estimated landmark takes the area of its nearest true landmark, and the local maps' labels are compared
with those areas by the adjusted Rand index and the normalised mutual information (scikit-learn).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def partition_scores(
    est_positions_m: Array,
    est_labels: NDArray[np.int64],
    true_positions_m: Array,
    true_areas: NDArray[np.str_],
    radius_m: float,
) -> dict[str, Any]:
    """Adjusted Rand index and NMI of the landmarks' local maps against the areas that hold them.

    Each estimated landmark (already in the truth's world frame) takes the area of the nearest true landmark
    within ``radius_m``; landmarks with none are left out and counted. The true area of a landmark is the area
    whose wall or floor holds it, wherever it was seen from, while a landmark's local map is the map active when
    it was first seen unless a split carried it into the new map (the new cluster's landmarks): landmarks of
    the next area seen through a door that the cut leaves on the old side stay in the old map and count
    against it even when the split is exact.

    Both scores are given only when the scored landmarks span at least two true areas and two local maps:
    with a single class on either side ARI and NMI are 0 (or 1, when both sides have one class) by
    construction, whatever the detector did; ``note`` then says why they are None.

    Returns:
        dict with ``ari``, ``nmi`` (None when not defined, see above), ``note`` (why, or None), ``n_scored``,
        ``n_unmatched`` and ``composition`` (per local map, the number of scored landmarks of each true area).
    """
    from scipy.spatial import cKDTree

    out: dict[str, Any] = {"ari": None, "nmi": None, "note": None, "n_scored": 0, "composition": []}
    out["n_unmatched"] = int(len(est_positions_m))
    if len(est_positions_m) == 0 or len(true_positions_m) == 0:
        out["note"] = "n/a: no landmarks to score"
        return out
    dist, idx = cKDTree(true_positions_m).query(est_positions_m, distance_upper_bound=radius_m)
    ok = np.isfinite(dist)
    out["n_scored"], out["n_unmatched"] = int(ok.sum()), int((~ok).sum())
    truth = true_areas[idx[ok]]
    pred = np.asarray(est_labels)[ok]
    out["composition"] = [
        {
            "local_map": int(m),
            "areas": {
                str(a): int(n) for a, n in zip(*np.unique(truth[pred == m], return_counts=True), strict=True)
            },
        }
        for m in np.unique(pred)
    ]
    n_areas, n_maps = len(np.unique(truth)), len(np.unique(pred))
    if ok.sum() < 2:
        out["note"] = f"n/a: {int(ok.sum())} landmark(s) within {radius_m:.2f} m of a true one"
    elif n_areas < 2 or n_maps < 2:
        side = "true area" if n_areas < 2 else "local map"
        out["note"] = f"n/a: all {int(ok.sum())} scored landmarks are in one {side}"
    else:
        # scikit-learn (about 1 s to import) only where a partition is scored.
        from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

        out["ari"] = float(adjusted_rand_score(truth, pred))
        out["nmi"] = float(normalized_mutual_info_score(truth, pred))
    return out
