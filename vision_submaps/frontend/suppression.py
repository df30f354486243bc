"""Nested suppression of overlapping ellipses: MSER reports chains of nested near-duplicates, one is kept per nest.

:func:`overlapping_pairs` finds the pairs of ellipses whose IoU exceeds a threshold (cheap necessary tests
first, then the sampled IoU of :func:`vision_submaps.frontend.ellipses.ellipse_iou`); :func:`suppress_nested`
keeps the best region of each nest greedily, and :func:`nest_persistence` scores a region by how many members of
its nest are nearly the same region (a discrete measure of MSER stability).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .ellipses import ellipse_axes, ellipse_iou, inv2

#: Overlapping ellipse pairs of :func:`overlapping_pairs`: (P,) first indices, (P,) second indices, (P,) IoU.
OverlapPairs = tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]


def overlapping_pairs(
    center_px: NDArray[np.float64], shape_px2: NDArray[np.float64], iou_min: float
) -> OverlapPairs:
    """All pairs of ellipses whose intersection over union exceeds ``iou_min``.

    Only pairs that can reach that IoU are sampled: the area ratio must exceed ``iou_min`` (IoU <= small/large
    area), the centres must be closer than the sum of the major axes, and their Mahalanobis offset in the larger
    ellipse's metric must be below ``2 (1 - iou_min)``; the IoU itself is sampled (:func:`ellipse_iou`, 64
    samples).

    Args:
        center_px: (N, 2) centres, pixels.
        shape_px2: (N, 2, 2) ellipse matrices, pixels².
        iou_min: IoU threshold in (0, 1).

    Returns:
        ``(i, j, iou)``: (P,) indices of the two ellipses of each pair (each unordered pair once) and (P,) their
        IoU, every one above ``iou_min``.
    """
    n = center_px.shape[0]
    area = np.sqrt(np.maximum(shape_px2[:, 0, 0] * shape_px2[:, 1, 1] - shape_px2[:, 0, 1] ** 2, 0.0))
    major = ellipse_axes(shape_px2)[0][:, 0]
    # Candidate pairs (i < j): IoU <= small/large area, so the log areas differ by less than -log(iou_min),
    # and the centres of overlapping ellipses are closer than major_i + major_j. Regions sorted by log area
    # make the first condition a band: for sorted position p, the positions q > p up to the first one with
    # la[q] - la[p] >= max_gap (a slightly wider range from searchsorted, then the exact test).
    log_area = np.log(np.maximum(area, 1e-300))
    by_area = np.argsort(log_area, kind="stable")
    la = log_area[by_area]
    max_gap = -np.log(iou_min)
    pos = np.arange(n)
    hi = np.searchsorted(la, la + max_gap * (1.0 + 1e-9) + 1e-9, side="right")
    count = np.maximum(hi - pos - 1, 0)
    p_s = np.repeat(pos, count)
    q_s = p_s + 1 + (np.arange(p_s.size) - np.repeat(np.cumsum(count) - count, count))
    band = la[q_s] - la[p_s] < max_gap
    p_s, q_s = p_s[band], q_s[band]
    # Centre distance test on the area-sorted coordinates (contiguous gathers).
    xs, ys, ms = center_px[by_area, 0], center_px[by_area, 1], major[by_area]
    dx, dy, reach = xs[p_s] - xs[q_s], ys[p_s] - ys[q_s], ms[p_s] + ms[q_s]
    near = dx * dx + dy * dy < reach * reach
    ii, jj = by_area[p_s[near]], by_area[q_s[near]]
    # Necessary condition before the sampled IoU: two discs of radius r offset by δ have IoU < t once
    # δ > 2 (1 - t) r; measured in the metric of the larger ellipse (the smaller Mahalanobis offset).
    big = np.where(area[ii] >= area[jj], ii, jj)
    inv = inv2(shape_px2[big])
    dlt = center_px[ii] - center_px[jj]
    maha2 = (
        inv[:, 0, 0] * dlt[:, 0] ** 2
        + 2 * inv[:, 0, 1] * dlt[:, 0] * dlt[:, 1]
        + inv[:, 1, 1] * dlt[:, 1] ** 2
    )
    close = maha2 <= (2.0 * (1.0 - iou_min)) ** 2
    ii, jj = ii[close], jj[close]
    iou = ellipse_iou(center_px[ii], shape_px2[ii], center_px[jj], shape_px2[jj], n_samples=64)
    over = iou > iou_min
    return ii[over].astype(np.intp), jj[over].astype(np.intp), iou[over]


def _greedy_keep(order: NDArray[np.intp], ii: NDArray[np.intp], jj: NDArray[np.intp]) -> NDArray[np.intp]:
    """Greedy suppression over conflicting pairs: visiting ``order`` (best first), a region is dropped iff a
    region it conflicts with (``ii[k]``, ``jj[k]``) was visited before it and kept. Returns the kept indices in
    visiting order."""
    n = order.shape[0]
    rank = np.empty(n, dtype=np.intp)
    rank[order] = np.arange(n)
    better, worse = np.where(rank[ii] < rank[jj], ii, jj), np.where(rank[ii] < rank[jj], jj, ii)
    # Pairs by the rank of their worse region: when a region's pairs come up, every better region's fate is
    # already settled (it was the worse region of earlier pairs, or of none and kept).
    by_rank = np.argsort(rank[worse], kind="stable")
    kept = [True] * n
    for w_i, b_i in zip(worse[by_rank].tolist(), better[by_rank].tolist(), strict=True):
        if kept[b_i]:
            kept[w_i] = False
    keep = np.asarray(kept, dtype=bool)
    return order[keep[order]].astype(np.intp)


def suppress_nested(
    center_px: NDArray[np.float64],
    shape_px2: NDArray[np.float64],
    score: NDArray[np.float64],
    iou_max: float,
    pairs: OverlapPairs | None = None,
) -> NDArray[np.intp]:
    """Greedy non-maximum suppression of overlapping ellipses.

    Regions are visited by decreasing ``score``; a region is kept unless a kept region overlaps it with an
    intersection over union above ``iou_max`` (pairs from :func:`overlapping_pairs`).

    Args:
        center_px: (N, 2) centres, pixels.
        shape_px2: (N, 2, 2) ellipse matrices, pixels².
        score: (N,) larger is better.
        iou_max: IoU above which the worse region is dropped.
        pairs: precomputed :func:`overlapping_pairs` output at an IoU threshold <= ``iou_max`` (optional).

    Returns:
        (K,) indices of the kept regions, in decreasing score order.
    """
    n = center_px.shape[0]
    if n == 0:
        return np.zeros((0,), dtype=np.intp)
    order = np.argsort(-score, kind="stable")
    if iou_max >= 1.0:
        return order.astype(np.intp)
    ii, jj, iou = pairs if pairs is not None else overlapping_pairs(center_px, shape_px2, iou_max)
    over = iou > iou_max
    return _greedy_keep(order, ii[over], jj[over])


def nest_persistence(
    center_px: NDArray[np.float64],
    shape_px2: NDArray[np.float64],
    polarity: NDArray[np.int8],
    nest_iou: float,
    pairs: OverlapPairs | None = None,
) -> NDArray[np.int64]:
    """Persistence of each extremal region: how many regions of its nest are nearly the same region.

    MSER reports a blob once per stable threshold range, as a chain of nested regions; a blob whose region
    barely changes over many grey levels comes out as many near-identical members. The persistence of region
    ``i`` is ``1 + #{j : polarity_j = polarity_i, IoU(i, j) > nest_iou}``: 1 for a region stable at one level
    only, large for a blob that keeps its shape over a long range of thresholds (a discrete measure of the
    stability that MSER maximises, Matas et al. 2002).

    Args:
        center_px: (N, 2) centres, pixels.
        shape_px2: (N, 2, 2) ellipse matrices, pixels².
        polarity: (N,) +1 bright / -1 dark regions.
        nest_iou: IoU above which two regions of one polarity count as the same region.
        pairs: precomputed :func:`overlapping_pairs` output at an IoU threshold <= ``nest_iou`` (optional).

    Returns:
        (N,) int64 persistence >= 1.
    """
    n = center_px.shape[0]
    ii, jj, iou = pairs if pairs is not None else overlapping_pairs(center_px, shape_px2, nest_iou)
    same = (iou > nest_iou) & (polarity[ii] == polarity[jj])
    return 1 + np.bincount(ii[same], minlength=n) + np.bincount(jj[same], minlength=n)
