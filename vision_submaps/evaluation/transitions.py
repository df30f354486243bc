"""Scoring of the detected area changes against the true ones, and their spread across runs of one world.

Detections and truths are matched one-to-one, nearest first, within a tolerance in metres of travel along the
true path (or in frames when there are no true poses); see :mod:`vision_submaps.evaluation.evaluate` for the
definitions of detected and true transitions, precision, recall and F1.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import InputError

from .config import EvaluationConfig
from .truth import Truth

Array = NDArray[np.float64]


def match_transitions(
    detected: NDArray[np.int64],
    true: NDArray[np.int64],
    travelled_m: Array | None,
    cfg: EvaluationConfig = EvaluationConfig(),
    source: str | Path = "truth",
) -> dict[str, Any]:
    """Match detected to true transition frames one-to-one (nearest pairs first) within the tolerance.

    Args:
        detected: (D,) frame indices of detected transitions.
        true: (T,) frame indices of true transitions.
        travelled_m: (F,) distance travelled at each frame (metres), or None to use frames.
        cfg: tolerances.
        source: the truth's file, named in the error.

    Returns:
        dict with ``per_transition`` (one entry per true transition: detected frame or None, error in frames
        and metres (detected minus true, positive = late)), ``precision``, ``recall``, ``f1``,
        ``false_splits`` (frames), ``missed`` (frames), ``median_abs_error_m``, ``mean_abs_error_m``,
        ``mean_abs_error_frames``, ``tolerance`` (None when there was nothing to match).

    Raises:
        InputError: no travel and no tolerance in frames, with detections and truths to match.
    """
    detected = np.asarray(detected, dtype=np.int64)
    true = np.asarray(true, dtype=np.int64)
    use_frames = travelled_m is None or cfg.tolerance_frames is not None
    # With no true or no detected transition nothing is matched and the tolerance does not matter.
    nothing_to_match = len(detected) == 0 or len(true) == 0
    if use_frames and cfg.tolerance_frames is None and not nothing_to_match:
        raise InputError(Path(source), "no true poses to measure travel: give a tolerance in frames")
    tol, tolerance = _tolerance(cfg, use_frames)
    used_d, used_t = _match_nearest_first(detected, true, None if use_frames else travelled_m, tol)
    per, errs_m, errs_f = _per_transition(detected, true, used_t, travelled_m)
    precision, recall, f1 = _precision_recall_f1(len(used_t), len(detected), len(true))
    return {
        "per_transition": per,
        "n_true": int(len(true)),
        "n_detected": int(len(detected)),
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "false_splits": [int(detected[i]) for i in range(len(detected)) if i not in used_d],
        "missed": [int(true[j]) for j in range(len(true)) if j not in used_t],
        "median_abs_error_m": float(np.median(errs_m)) if errs_m else None,
        "mean_abs_error_m": float(np.mean(errs_m)) if errs_m else None,
        "mean_abs_error_frames": float(np.mean(errs_f)) if errs_f else None,
        "tolerance": tolerance,
    }


def _tolerance(cfg: EvaluationConfig, use_frames: bool) -> tuple[float, dict[str, Any] | None]:
    """The matching tolerance (frames or metres) and its entry of the report (None: no tolerance in frames)."""
    if use_frames:
        tol = float(cfg.tolerance_frames) if cfg.tolerance_frames is not None else 0.0
        tolerance: dict[str, Any] | None = None if cfg.tolerance_frames is None else {"frames": int(tol)}
    else:
        tol = cfg.tolerance_m
        tolerance = {"metres": tol}
    return tol, tolerance


def _travel_between(travelled_m: Array, a: int, b: int) -> float:
    """Travel from frame ``b`` to frame ``a`` (metres; frames past the last one count as the last)."""
    n = len(travelled_m) - 1
    return float(travelled_m[min(a, n)] - travelled_m[min(b, n)])


def _match_nearest_first(
    detected: NDArray[np.int64], true: NDArray[np.int64], travelled_m: Array | None, tol: float
) -> tuple[set[int], dict[int, int]]:
    """Greedy one-to-one matching, nearest pairs first, of pairs at most ``tol`` apart (in metres of travel,
    or in frames when ``travelled_m`` is None).

    Returns:
        The matched detections' indices and, per matched true transition's index, its detection's index.
    """

    def dist(d: int, t: int) -> float:
        if travelled_m is None:
            return float(abs(d - t))
        return abs(_travel_between(travelled_m, d, t))

    pairs = sorted((dist(int(d), int(t)), i, j) for i, d in enumerate(detected) for j, t in enumerate(true))
    used_d: set[int] = set()
    used_t: dict[int, int] = {}
    for cost, i, j in pairs:
        if cost > tol:
            break
        if i in used_d or j in used_t:
            continue
        used_d.add(i)
        used_t[j] = i
    return used_d, used_t


def _per_transition(
    detected: NDArray[np.int64], true: NDArray[np.int64], used_t: dict[int, int], travelled_m: Array | None
) -> tuple[list[dict[str, Any]], list[float], list[int]]:
    """One entry per true transition (its detection and errors), and the absolute errors in metres and in frames
    of the matched ones."""
    per = []
    errs_m: list[float] = []
    errs_f: list[int] = []
    for j, t in enumerate(true):
        entry: dict[str, Any] = {
            "true_frame": int(t),
            "detected_frame": None,
            "error_frames": None,
            "error_m": None,
        }
        if j in used_t:
            d = int(detected[used_t[j]])
            entry["detected_frame"] = d
            entry["error_frames"] = d - int(t)
            errs_f.append(abs(d - int(t)))
            if travelled_m is not None:
                err = _travel_between(travelled_m, d, int(t))
                entry["error_m"] = err
                errs_m.append(abs(err))
        per.append(entry)
    return per, errs_m, errs_f


def _precision_recall_f1(matched: int, n_detected: int, n_true: int) -> tuple[float, float, float]:
    """Precision, recall and F1; with no true and no detected transitions precision and recall are 1."""
    precision = matched / n_detected if n_detected else (1.0 if n_true == 0 else 0.0)
    recall = matched / n_true if n_true else (1.0 if n_detected == 0 else 0.0)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return precision, recall, f1


def travel_along_truth(truth: Truth, est_positions_m: Array | None) -> Array | None:
    """(F,) distance travelled up to each frame, metres: along the true path, and along the estimated path for
    the steps into or out of frames without a true pose.

    Args:
        truth: the truth (F frames).
        est_positions_m: (F, 3) estimated camera centres per frame (NaN where the run has none), or None.

    Returns:
        The travel, or None when there are no true poses, or when a step is known on neither path.
    """
    if truth.positions_m is None:
        return None
    steps = np.linalg.norm(np.diff(truth.positions_m, axis=0), axis=1)
    if est_positions_m is not None:
        est_steps = np.linalg.norm(np.diff(est_positions_m, axis=0), axis=1)
        steps = np.where(np.isfinite(steps), steps, est_steps)
    if not np.all(np.isfinite(steps)):
        return None
    return np.concatenate([[0.0], np.cumsum(steps)])


def split_consistency(reports: list[dict[str, Any]]) -> dict[str, Any]:
    """Where, in world coordinates, each true transition was detected in several runs of the same world.

    For every true transition (keyed ``from_area->to_area``) the detected camera position of each run is
    listed, and the spread is the largest distance between two runs' positions (metres). The paper's claim is
    that the same submaps appear whatever the path: a small spread.
    """
    by_key: dict[str, list[dict[str, Any]]] = {}
    for rep in reports:
        positions = {p["frame"]: p["position_m"] for p in rep.get("split_positions_m", [])}
        for entry in rep["transitions"]["per_transition"]:
            key = f"{entry.get('from_area', '?')}->{entry.get('to_area', '?')}"
            d = entry["detected_frame"]
            by_key.setdefault(key, []).append(
                {
                    "results": rep["results"],
                    "detected_frame": d,
                    "position_m": positions.get(d) if d is not None else None,
                }
            )
    out: dict[str, Any] = {}
    for key, runs in by_key.items():
        pts = np.array([r["position_m"] for r in runs if r["position_m"] is not None]).reshape(-1, 3)
        spread = float(max(np.linalg.norm(a - b) for a in pts for b in pts)) if len(pts) >= 2 else None
        out[key] = {"runs": runs, "spread_m": spread, "n_detected": int(len(pts))}
    return out
