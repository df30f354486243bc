"""Evaluation of a results folder against ground truth: area-change frames, trajectory, landmark partition.

:func:`evaluate_results` reads a results folder written by ``run`` and a truth source (a sequence in the
project's layout, or an annotation file), and returns a JSON-ready dict; the scores themselves work on plain
arrays (:mod:`~vision_submaps.evaluation.transitions`, :mod:`~vision_submaps.evaluation.trajectory`,
:mod:`~vision_submaps.evaluation.partitions`).

Definitions (documented once, used by ``evaluate`` and ``compare``):
    * A **detected transition** is a frame where the active local map changes (``new_area == 1`` in
      ``frames.csv``): a split that creates a map or the re-entry of an old one. Not counted: a
      **recognition** (``event`` ``recognised`` in ``frames.csv``; ``local_maps.json`` edge of kind
      ``recognised``), when a map created at a recent split is identified as a closed map of the same place
      and the robot continues in that one — the active map changes (``new_area`` is 1) but the area does
      not; the split that created the young map was the area change. ``evaluation.json`` lists these frames
      under ``recognitions``. The frame of a detected
      transition is the detector's dating of the entry into the new area (``entered_frame`` of the
      ``local_maps.json`` edge; the decision comes later, once the evidence has persisted, and is the frame
      flagged in ``frames.csv``); ``evaluation.json`` lists both under ``decisions``.
    * A **true transition** is the first frame whose camera centre lies in a new area (``transitions.csv``).
    * Detections and truths are matched one-to-one, nearest first, when they are at most ``tolerance_m``
      metres of travel apart along the *true* path (or ``tolerance_frames`` frames when no true poses exist).
      Unmatched detections are **false splits**, unmatched truths are **missed transitions**.
    * Precision = matched / detected, recall = matched / true; with no true and no detected transitions both
      are 1 (nothing to find, nothing wrongly found); F1 is their harmonic mean.
    * **ATE** is the RMSE of camera centres after the rigid (SE(3), no scale: stereo fixes the scale) Umeyama
      alignment of the estimate to the truth; **RPE** is the RMSE of the relative translation error over
      the pairs of scored frames ``delta`` frames apart (n/a, with the reason, when there is none).
    * The **landmark partition** score (ARI, NMI) compares each landmark's local map with the area that
      physically holds its nearest true landmark; it is n/a when either side has a single class (see
      :func:`~vision_submaps.evaluation.partitions.partition_scores` for when it misleads).
    * The truth must be of the run's sequence; a run that stopped early is scored on its processed frames, and
      a recording's ground truth on the frames it covers
      (:func:`~vision_submaps.evaluation.truth_check.match_run_and_truth`, :func:`evaluate_results`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.areas.topology import RECOGNISED_EVENT
from vision_submaps.core.errors import InputError
from vision_submaps.core.geometry import se3_inverse

from .config import EvaluationConfig
from .partitions import partition_scores
from .results import detector_name, read_results, read_run_json
from .trajectory import trajectory_errors
from .transitions import match_transitions, travel_along_truth
from .truth import Truth, read_truth
from .truth_check import frame_range, match_run_and_truth

Array = NDArray[np.float64]


def evaluate_results(
    results: str | Path,
    truth_path: str | Path,
    cfg: EvaluationConfig = EvaluationConfig(),
    loaded: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate a results folder against the truth (see the module docstring for the definitions).

    The truth is checked against the run and clipped to its processed frames
    (:func:`~vision_submaps.evaluation.truth_check.match_run_and_truth`). Trajectory and landmark partition are
    scored on the frames with a true pose; the transitions on every frame the area annotation covers, with the
    travel across frames without a true pose measured along the estimated path
    (:func:`~vision_submaps.evaluation.transitions.travel_along_truth`).

    Args:
        results: the results folder of ``run``.
        truth_path: a truth source (see :func:`~vision_submaps.evaluation.truth.read_truth`).
        cfg: tolerances.
        loaded: what :func:`~vision_submaps.evaluation.results.read_results` returned for ``results``, when the
            caller has read it already.

    Returns:
        A JSON-ready dict: ``results``, ``truth``, ``detector``, ``n_frames``, ``n_local_maps``,
        ``warnings`` (one line each: a run that stopped early, partial ground truth), ``recognitions``,
        ``decisions``, ``transitions`` (:func:`~vision_submaps.evaluation.transitions.match_transitions`), and
        when there are true poses ``split_positions_m``, ``pose_coverage`` and ``trajectory``
        (:func:`~vision_submaps.evaluation.trajectory.trajectory_errors`), and with true landmarks
        ``partition`` (:func:`~vision_submaps.evaluation.partitions.partition_scores`).

    Raises:
        InputError: truth or results missing, truth of another sequence (frame counts or timestamps differ),
            no true poses and no tolerance in frames.
    """
    results = Path(results)
    truth_path = Path(truth_path)
    res = loaded if loaded is not None else read_results(results)
    truth, warnings = match_run_and_truth(results, res, read_truth(truth_path), truth_path)
    frames = res["frames"]
    recognised, decided, detected = _detected_transitions(res)
    traj_frames = _trajectory_frames(res)
    travelled = travel_along_truth(truth, _estimated_positions(truth, res, traj_frames))
    report: dict[str, Any] = {
        "results": str(results),
        "truth": str(truth.source),
        "detector": detector_name(read_run_json(results)),
        "n_frames": int(len(frames)),
        "n_local_maps": int(len(np.unique(res["local_map"]))),
        "warnings": warnings,
        "recognitions": recognised.tolist(),
        "decisions": [
            {"decided_frame": int(a), "entered_frame": int(b)} for a, b in zip(decided, detected, strict=True)
        ],
        "transitions": _scored_transitions(detected, truth, travelled, cfg),
    }
    if truth.positions_m is None:
        return report
    report["pose_coverage"] = _pose_coverage(frames, truth, warnings)
    report["split_positions_m"] = _split_positions(truth, detected)
    if truth.T_world_cam is None or traj_frames is None:
        return report
    keep = truth.has_pose[traj_frames]
    est_T, true_T = res["T_world_cam"][keep], truth.T_world_cam[traj_frames[keep]]
    if len(est_T) == 0:
        return report
    report["trajectory"] = trajectory_errors(est_T, true_T, cfg.rpe_delta_frames, traj_frames[keep])
    if truth.landmark_positions_m is not None and "landmarks" in res and truth.landmark_areas is not None:
        report["partition"] = _landmark_partition(res["landmarks"], truth, est_T, true_T, cfg)
    return report


def _detected_transitions(
    res: dict[str, Any],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """The recognitions, the frames where the detected transitions were decided, and the frames their entries
    are dated at (the detected transitions).

    A recognition (a map created at a recent split identified as a closed map of the same place) changes
    the active map but not the area: it is not a detected transition. A split is decided once its evidence
    has persisted; the detector dates the entry into the new area earlier (edge field ``entered_frame``).
    The dated frame is the detected area change.
    """
    frames = res["frames"]
    changed = res["new_area"] == 1
    is_recognition = res["event"] == RECOGNISED_EVENT
    recognised = frames[changed & is_recognition].astype(np.int64)
    decided = frames[changed & ~is_recognition]
    edges = res.get("local_maps", {}).get("edges", [])
    dated = {int(e["frame"]): int(e.get("entered_frame", e["frame"])) for e in edges}
    detected = np.array([dated.get(int(f), int(f)) for f in decided], dtype=np.int64)
    return recognised, decided, detected


def _trajectory_frames(res: dict[str, Any]) -> NDArray[np.int64] | None:
    """The frame of each trajectory pose (the frame with its timestamp), or None without a trajectory."""
    if "T_world_cam" not in res:
        return None
    frames = res["frames"]
    idx = np.clip(np.searchsorted(res["timestamps_s"], res["traj_times_s"]), 0, len(frames) - 1)
    return frames[idx].astype(np.int64)


def _estimated_positions(
    truth: Truth, res: dict[str, Any], traj_frames: NDArray[np.int64] | None
) -> Array | None:
    """(F, 3) estimated camera centre per frame of the truth (NaN where the run has none), or None without true
    poses or without a trajectory."""
    if truth.positions_m is None or traj_frames is None:
        return None
    est_pos = np.full((len(truth.positions_m), 3), np.nan)
    est_pos[traj_frames] = res["T_world_cam"][:, :3, 3]
    return est_pos


def _scored_transitions(
    detected: NDArray[np.int64], truth: Truth, travelled: Array | None, cfg: EvaluationConfig
) -> dict[str, Any]:
    """:func:`~vision_submaps.evaluation.transitions.match_transitions` of the detected against the true
    transitions, each true transition's entry naming the areas it goes from and to."""
    true_frames = np.array([t[0] for t in truth.transitions], dtype=np.int64)
    scored = match_transitions(detected, true_frames, travelled, cfg, truth.source)
    for entry, (_, a, b) in zip(scored["per_transition"], truth.transitions, strict=True):
        entry["from_area"], entry["to_area"] = a, b
    return scored


def _pose_coverage(frames: NDArray[np.int64], truth: Truth, warnings: list[str]) -> dict[str, Any]:
    """How many processed frames have a true pose, and the first and last of them when not all have one (then
    with a warning appended to ``warnings``).

    Raises:
        InputError: no processed frame has a true pose.
    """
    covered = frames[truth.has_pose[frames]].astype(np.int64)
    coverage: dict[str, Any] = {"frames": int(len(covered)), "first": None, "last": None}
    if len(covered) < len(frames):
        if len(covered) == 0:
            raise InputError(truth.source, "no processed frame has a ground-truth pose")
        coverage.update(first=int(covered[0]), last=int(covered[-1]))
        warnings.append(
            f"ground truth covers frames {frame_range(covered)} ({len(covered)} of {len(frames)}): trajectory "
            "and landmarks scored on those, transitions on all frames"
        )
    return coverage


def _split_positions(truth: Truth, detected: NDArray[np.int64]) -> list[dict[str, Any]]:
    """The true camera centre at each detected transition that has a true pose."""
    assert truth.positions_m is not None
    has_pose = truth.has_pose
    return [
        {"frame": int(d), "position_m": truth.positions_m[int(d)].tolist()}
        for d in detected
        if int(d) < len(truth.positions_m) and has_pose[int(d)]
    ]


def _landmark_partition(
    lm: dict[str, Any], truth: Truth, est_T: Array, true_T: Array, cfg: EvaluationConfig
) -> dict[str, Any]:
    """:func:`~vision_submaps.evaluation.partitions.partition_scores` of the run's landmarks (``landmarks.ply``
    columns) against the true ones.

    The run's world frame is its first camera: the landmarks are brought into the truth's world frame by the
    first pose with a true pose (``est_T[0]``, ``true_T[0]``).
    """
    assert truth.landmark_positions_m is not None and truth.landmark_areas is not None
    T_true_run = true_T[0] @ se3_inverse(est_T[0])
    P = np.column_stack([lm["x"], lm["y"], lm["z"]])
    P = P @ T_true_run[:3, :3].T + T_true_run[:3, 3]
    return partition_scores(
        P,
        np.asarray(lm["local_map"], dtype=np.int64),
        truth.landmark_positions_m,
        truth.landmark_areas,
        cfg.landmark_match_radius_m,
    )


def summary_row(report: dict[str, Any]) -> dict[str, Any]:
    """One line of a report for a table over several results folders.

    Returns:
        dict with ``results``, ``detector``, ``f1``, ``false_splits`` and ``missed`` (counts),
        ``median_abs_error_m`` and ``ate_percent_of_travel`` (None when not measured).
    """
    tr = report["transitions"]
    traj = report.get("trajectory") or {}
    ate = traj.get("ate_percent_of_travel")
    return {
        "results": report["results"],
        "detector": report.get("detector"),
        "f1": tr["f1"],
        "false_splits": len(tr["false_splits"]),
        "missed": len(tr["missed"]),
        "median_abs_error_m": tr.get("median_abs_error_m"),
        "ate_percent_of_travel": None if ate is None or not np.isfinite(ate) else float(ate),
    }
