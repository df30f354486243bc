"""Pairing left and right images by timestamp, for layouts that list each camera's images separately.

Equal timestamps pair first; the others pair with their mutually nearest partner within a fraction of the
frame period (:data:`PAIR_TOLERANCE_FRAC`), so a frame without its partner is reported and skipped, never
mis-paired.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vision_submaps.datasets.base import FrameRef

log = logging.getLogger(__name__)

#: Left and right timestamps that differ by at most this fraction of the frame period belong to one pair.
PAIR_TOLERANCE_FRAC = 0.1


def nearest_index(sorted_values: ArrayLike, queries: ArrayLike) -> NDArray[np.intp]:
    """For each query, the index of the nearest of ``sorted_values`` (increasing, at least one value)."""
    v, q = np.asarray(sorted_values), np.asarray(queries)
    k = np.searchsorted(v, q)
    lo, hi = np.clip(k - 1, 0, v.size - 1), np.clip(k, 0, v.size - 1)
    return np.where(np.abs(v[lo] - q) <= np.abs(v[hi] - q), lo, hi)


def _nearest_pairs(left: list[int], right: list[int], tol: int) -> list[tuple[int, int]]:
    """Mutually nearest (left, right) timestamps at most ``tol`` apart (both lists sorted)."""
    if not left or not right or tol <= 0:
        return []
    lt, rt = np.asarray(left, dtype=np.int64), np.asarray(right, dtype=np.int64)
    to_r, to_l = nearest_index(rt, lt), nearest_index(lt, rt)
    return [
        (int(lt[i]), int(rt[j]))
        for i, j in enumerate(to_r)
        if to_l[j] == i and abs(int(rt[j]) - int(lt[i])) <= tol
    ]


def pair_by_timestamp(
    path: Path, left: dict[int, Path], right: dict[int, Path], scale_s: float
) -> tuple[list[FrameRef], list[str]]:
    """Pair left/right images by timestamp; report unpaired and missing files.

    Equal timestamps pair first (hardware-triggered rigs stamp both images alike). The others pair with their
    mutually nearest partner when the two differ by at most ``PAIR_TOLERANCE_FRAC`` of the frame period (the
    median step of the left timestamps): two cameras stamped separately differ by a little every frame, and a
    neighbouring frame is ten times farther away, so nothing is mis-paired. The pair takes the left image's
    timestamp.
    """
    notes = []
    stamps_l = sorted(left)
    period = int(np.median(np.diff(stamps_l))) if len(stamps_l) > 1 else 0
    exact = set(left) & set(right)
    near = _nearest_pairs(
        sorted(set(left) - exact), sorted(set(right) - exact), int(PAIR_TOLERANCE_FRAC * period)
    )
    if near:
        worst = max(abs(r - lft) for lft, r in near) * scale_s
        log.info(
            "%s: %d pair(s) matched by nearest timestamp (left and right differ by up to %.3g ms)",
            path,
            len(near),
            1e3 * worst,
        )
    right = dict(right)
    for lft, r in near:
        right[lft] = right.pop(r)
    only_left = sorted(set(left) - set(right))
    only_right = sorted(set(right) - set(left))
    if only_left:
        notes.append(
            f"{path}: {len(only_left)} left image(s) without a right partner skipped (first at t={only_left[0]})"
        )
    if only_right:
        notes.append(
            f"{path}: {len(only_right)} right image(s) without a left partner skipped (first at t={only_right[0]})"
        )
    frames: list[FrameRef] = []
    missing: list[Path] = []
    for stamp in sorted(set(left) & set(right)):
        lp, rp = left[stamp], right[stamp]
        absent = [p for p in (lp, rp) if not p.is_file()]
        if absent:
            missing.extend(absent)
            continue
        frames.append(FrameRef(len(frames), stamp * scale_s, lp, rp))
    if missing:
        notes.append(
            f"{path}: {len(missing)} listed image file(s) do not exist and were skipped (first: {missing[0]})"
        )
    return frames, notes
