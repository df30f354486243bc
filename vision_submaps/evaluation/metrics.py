"""Evaluation of area-change frames, landmark partitions and trajectories against ground truth.

Everything here works on plain arrays; :func:`evaluate_results` reads a results folder written by ``run`` and
a truth source (a sequence in the project's layout, or an annotation file), and returns a JSON-ready dict.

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
      :func:`partition_scores` for when it misleads).
    * The truth must be of the run's sequence; a run that stopped early is scored on its processed frames, and
      a recording's ground truth on the frames it covers (:func:`match_run_and_truth`,
      :func:`evaluate_results`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

from vision_submaps.areas.topology import RECOGNISED_EVENT
from vision_submaps.camera.rig import StereoRig, read_rig
from vision_submaps.core.errors import InputError, SequenceError
from vision_submaps.core.formats import read_csv, read_json, read_tum
from vision_submaps.core.geometry import se3_inverse, so3_exp, so3_log
from vision_submaps.datasets.sequence import nearest_index, open_sequence

log = logging.getLogger(__name__)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EvaluationConfig:
    """How detections are scored."""

    tolerance_m: float = 1.0  # a detection within this travel distance (metres, along the true path) matches
    tolerance_frames: int | None = None  # used instead of metres when set, or when no true poses exist
    landmark_match_radius_m: float = (
        0.35  # an estimated landmark takes the area of the nearest true one within this
    )
    rpe_delta_frames: int = 10  # frame offset of the relative pose error


@dataclass(frozen=True)
class Truth:
    """Ground truth of one sequence for evaluation.

    Attributes:
        timestamps_s: (F,) frame timestamps (seconds).
        positions_m: (F, 3) true camera centres in the truth's world frame, or None (annotation only).
        T_world_cam: (F, 4, 4) true poses of the rectified left camera (the camera of ``trajectory.tum``), or
            None.
        transitions: list of (frame, from_area, to_area).
        frame_areas: (F,) area name per frame, or None.
        landmark_positions_m: (L, 3) true landmark positions (world), or None.
        landmark_areas: (L,) area name per true landmark, or None.
        source: where the truth came from.
        pose_valid: (F,) True where the frame has a true pose (a recording's ground truth may start after the
            first images or stop before the last); ``positions_m`` and ``T_world_cam`` are NaN elsewhere.
            None: every frame has one (when there are poses).
    """

    timestamps_s: Array
    positions_m: Array | None
    T_world_cam: Array | None
    transitions: list[tuple[int, str, str]]
    frame_areas: NDArray[np.str_] | None = None
    landmark_positions_m: Array | None = None
    landmark_areas: NDArray[np.str_] | None = None
    source: Path = field(default_factory=Path)
    pose_valid: NDArray[np.bool_] | None = None

    @property
    def has_pose(self) -> NDArray[np.bool_]:
        """(F,) True where the frame has a true pose (all False without poses)."""
        if self.positions_m is None:
            return np.zeros(len(self.timestamps_s), dtype=bool)
        if self.pose_valid is None:
            return np.ones(len(self.positions_m), dtype=bool)
        return self.pose_valid

    @property
    def travelled_m(self) -> Array | None:
        """(F,) cumulative distance travelled along the true path, metres.

        Frames without a true pose hold NaN, and a step into or out of one counts as zero (see
        :func:`travel_along_truth` for the travel across such frames).
        """
        if self.positions_m is None:
            return None
        steps = np.linalg.norm(np.diff(self.positions_m, axis=0), axis=1)
        out = np.concatenate([[0.0], np.cumsum(np.nan_to_num(steps, nan=0.0))])
        out[~self.has_pose] = np.nan
        return out


# ---------------------------------------------------------------------- transitions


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

    def dist(d: int, t: int) -> float:
        if use_frames:
            return float(abs(d - t))
        assert travelled_m is not None
        n = len(travelled_m) - 1
        return float(abs(travelled_m[min(d, n)] - travelled_m[min(t, n)]))

    if use_frames:
        tol = float(cfg.tolerance_frames) if cfg.tolerance_frames is not None else 0.0
        tolerance: dict[str, Any] | None = None if cfg.tolerance_frames is None else {"frames": int(tol)}
    else:
        tol = cfg.tolerance_m
        tolerance = {"metres": tol}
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
    per = []
    errs_m, errs_f = [], []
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
                n = len(travelled_m) - 1
                err = float(travelled_m[min(d, n)] - travelled_m[min(int(t), n)])
                entry["error_m"] = err
                errs_m.append(abs(err))
        per.append(entry)
    matched = len(used_t)
    precision = matched / len(detected) if len(detected) else (1.0 if len(true) == 0 else 0.0)
    recall = matched / len(true) if len(true) else (1.0 if len(detected) == 0 else 0.0)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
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


# ---------------------------------------------------------------------- trajectories


def umeyama_alignment(source: Array, target: Array) -> Array:
    """Rigid transform (4, 4) minimising ``sum |target - (R source + t)|²`` (Umeyama 1991, no scale).

    Args:
        source: (N, 3) points.
        target: (N, 3) corresponding points.
    """
    if len(source) < 3:
        T = np.eye(4)
        if len(source):
            T[:3, 3] = target.mean(0) - source.mean(0)
        return T
    mu_s, mu_t = source.mean(0), target.mean(0)
    C = (target - mu_t).T @ (source - mu_s) / len(source)
    U, _, Vt = np.linalg.svd(C)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = mu_t - R @ mu_s
    return T


def trajectory_errors(
    est_T: Array, true_T: Array, delta: int = 10, frames: NDArray[np.int64] | None = None
) -> dict[str, Any]:
    """ATE RMSE after rigid alignment and RPE (translation RMSE, rotation RMSE in degrees) over ``delta`` frames.

    Args:
        est_T: (N, 4, 4) estimated poses T_world_cam.
        true_T: (N, 4, 4) true poses of the same frames.
        delta: frame offset of the relative errors.
        frames: (N,) increasing frame index of each pose, or None for 0..N-1. The RPE pairs are the poses
            ``delta`` frames apart (a pose whose partner is not among them is left out).

    Returns:
        dict with ``ate_rmse_m``, ``ate_percent_of_travel``, ``rpe_trans_rmse_m``, ``rpe_rot_rmse_deg`` (NaN
        when no pair is ``delta`` frames apart; ``rpe_note`` then says why), ``rpe_delta_frames``,
        ``rpe_pairs``, ``travelled_m`` (along the true poses), ``n_poses``.
    """
    frames = np.arange(len(est_T)) if frames is None else np.asarray(frames, dtype=np.int64)
    A = umeyama_alignment(est_T[:, :3, 3], true_T[:, :3, 3])
    aligned = (est_T[:, :3, 3] @ A[:3, :3].T) + A[:3, 3]
    ate = float(np.sqrt(np.mean(np.sum((aligned - true_T[:, :3, 3]) ** 2, axis=1))))
    at = {int(f): i for i, f in enumerate(frames)}
    t_err, r_err = [], []
    for k, f in enumerate(frames):
        m = at.get(int(f) + delta)
        if m is None:
            continue
        rel_e = se3_inverse(est_T[k]) @ est_T[m]
        rel_t = se3_inverse(true_T[k]) @ true_T[m]
        E = se3_inverse(rel_t) @ rel_e
        t_err.append(float(np.linalg.norm(E[:3, 3])))
        r_err.append(float(np.degrees(np.linalg.norm(so3_log(E[:3, :3])))))
    length = float(np.sum(np.linalg.norm(np.diff(true_T[:, :3, 3], axis=0), axis=1)))
    out: dict[str, Any] = {
        "ate_rmse_m": ate,
        "ate_percent_of_travel": 100.0 * ate / length if length > 0 else float("nan"),
        "rpe_trans_rmse_m": float(np.sqrt(np.mean(np.square(t_err)))) if t_err else float("nan"),
        "rpe_rot_rmse_deg": float(np.sqrt(np.mean(np.square(r_err)))) if r_err else float("nan"),
        "rpe_delta_frames": delta,
        "rpe_pairs": len(t_err),
        "travelled_m": length,
        "n_poses": int(len(est_T)),
    }
    if not t_err:
        out["rpe_note"] = (
            f"n/a: fewer than {delta + 1} frames"
            if len(frames) <= delta
            else f"n/a: no two scored frames are {delta} frames apart"
        )
    return out


# ---------------------------------------------------------------------- landmark partitions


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
        out["ari"] = float(adjusted_rand_score(truth, pred))
        out["nmi"] = float(normalized_mutual_info_score(truth, pred))
    return out


# ---------------------------------------------------------------------- reading truth and results


def read_truth(path: str | Path) -> Truth:
    """Truth from a sequence folder or from an annotation file.

    * A sequence in the project's layout: everything in its ``groundtruth/`` folder.
    * A recording in another layout :func:`vision_submaps.datasets.sequence.open_sequence` reads (EuRoC/ASL, KITTI):
      the camera poses from its own ground truth (interpolated between the poses around each frame, each at
      most 50 ms away, or the nearest within 50 ms: see :func:`associate_poses`; turned from the raw into the
      rectified left camera, whose poses ``trajectory.tum`` holds) and the areas
      from an annotation file ``areas.csv`` in the sequence folder: ``frame,area`` (as ``vision-submaps
      generate --layout euroc`` writes it; frames counted after pairing, with a warning when the pairing
      skipped some) or ``timestamp,area`` (EuRoC's ``#timestamp [ns]``, or seconds; each row goes to the
      nearest frame, :func:`_timestamped_areas`).
    * An annotation file: a CSV with a header ``frame,area`` (the area of each annotated frame; a transition
      is every frame whose area differs from the previous annotated frame's) or ``frame,from_area,to_area``
      (transitions listed directly).

    Frame indices are those of ``frames.csv`` of the results.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "truth not found (give a sequence folder or an annotation CSV)")
    if path.is_file():
        return _truth_from_annotation(path)
    gt_dir = path / "groundtruth"
    if not gt_dir.is_dir():
        return _truth_from_recording(path)
    times, poses = read_tum(gt_dir / "poses.tum")
    if (path / "rig.yaml").is_file():
        # The layout's poses are of the (raw) left camera; the run's trajectory is of the rectified one.
        poses = _rectified_left(poses, read_rig(path / "rig.yaml"))
    trans_rows = read_csv(gt_dir / "transitions.csv", required=("frame", "from_area", "to_area"))
    transitions = [(int(r["frame"]), r["from_area"], r["to_area"]) for r in trans_rows]
    frame_areas = None
    if (gt_dir / "areas.csv").is_file():
        frame_areas = _truth_from_annotation(gt_dir / "areas.csv", n_frames=len(times)).frame_areas
    lm_pos = lm_area = None
    if (gt_dir / "landmarks.csv").is_file():
        rows = read_csv(gt_dir / "landmarks.csv", required=("area", "x_m", "y_m", "z_m"))
        lm_pos = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows]).reshape(-1, 3)
        lm_area = np.array([r["area"] for r in rows])
    return Truth(times, poses[:, :3, 3].copy(), poses, transitions, frame_areas, lm_pos, lm_area, gt_dir)


#: Largest gap between a frame and the ground-truth pose taken for it, seconds.
MAX_POSE_GAP_S = 0.05


def _rectified_left(T_world_left: NDArray[np.float64], rig: StereoRig) -> NDArray[np.float64]:
    """Ground-truth poses of the raw left camera as poses of the rectified left camera (the camera of the run's
    ``trajectory.tum``), rotated by R1 from it: ``T_world_rectleft = T_world_left @ T_left_rectleft``."""
    return T_world_left @ se3_inverse(rig.T_rectleft_left)


def _truth_from_recording(path: Path) -> Truth:
    """Truth of a recording in a layout ``open_sequence`` reads: its poses plus ``areas.csv`` (see read_truth).

    The poses are those of the rectified left camera (the camera of the run's ``trajectory.tum``). Frames the
    ground truth does not cover (real recordings often start their ground truth after the first images) get
    no pose (``pose_valid``).

    Raises:
        InputError: not a readable recording, no ``areas.csv``, or no frame has a ground-truth pose.
    """
    try:
        seq = open_sequence(path)
    except SequenceError as exc:
        raise InputError(
            path,
            "no groundtruth/ folder and not a recording with ground truth "
            f"(expected a sequence in the project's layout, a EuRoC/KITTI recording or an annotation CSV): {exc}",
        ) from None
    ann = path / "areas.csv"
    if not ann.is_file():
        raise InputError(ann, "no area annotation (a CSV frame,area naming the area of the annotated frames)")
    times = np.array([f.timestamp_s for f in seq.frames], dtype=np.float64)
    areas = _truth_from_annotation(ann, n_frames=times.size, frame_times_s=times, skipped=seq.skipped)
    frame_areas = areas.frame_areas
    if seq.groundtruth is None:
        return Truth(times, None, None, areas.transitions, frame_areas, source=ann)
    gt = seq.groundtruth
    poses, valid = associate_poses(gt.timestamps_s, gt.T_world_cam, times, MAX_POSE_GAP_S)
    if not valid.any():
        raise InputError(
            gt.source,
            f"no ground-truth pose within {1e3 * MAX_POSE_GAP_S:.0f} ms of any frame (frames at "
            f"{times[0]:.3f}–{times[-1]:.3f} s, poses at {gt.timestamps_s[0]:.3f}–{gt.timestamps_s[-1]:.3f} s)",
        )
    poses[valid] = _rectified_left(poses[valid], seq.rig)
    return Truth(
        times, poses[:, :3, 3].copy(), poses, areas.transitions, frame_areas, source=ann, pose_valid=valid
    )


def _frames_of_timestamps(path: Path, column: str, values: list[str], frame_times_s: Array) -> list[int]:
    """The frame nearest each annotated time (a ``timestamp`` column, see :func:`_truth_from_annotation`).

    Raises:
        InputError: a value that is not a number, or a time more than half a frame period from every frame.
    """
    unit = column.lower().replace(" ", "")
    seconds = unit.endswith(("[s]", "_s")) or (
        not unit.endswith(("[ns]", "_ns")) and any("." in v for v in values)
    )
    try:
        stamps = np.array([float(v) for v in values]) * (1.0 if seconds else 1e-9)
    except ValueError:
        raise InputError(path, f"the {column!r} column must hold numbers") from None
    period = float(np.median(np.diff(frame_times_s))) if frame_times_s.size > 1 else math.inf
    k = nearest_index(frame_times_s, stamps)
    far = np.abs(frame_times_s[k] - stamps) > 0.5 * period
    if np.any(far):
        t = float(stamps[np.flatnonzero(far)[0]])
        raise InputError(
            path,
            f"{int(far.sum())} annotated time(s) match no frame (first {t:.3f} s; frames at "
            f"{frame_times_s[0]:.3f}–{frame_times_s[-1]:.3f} s)",
        )
    return [int(v) for v in k]


def associate_poses(
    pose_times_s: Array, T_world_cam: Array, frame_times_s: Array, max_gap_s: float
) -> tuple[Array, NDArray[np.bool_]]:
    """Poses at the frame times: interpolated between the two poses around a frame, each at most ``max_gap_s``
    away, else the nearest pose when it is at most ``max_gap_s`` away, else none.

    The interpolation is linear in the position and along the geodesic in the rotation,
    ``R = R_a exp(α log(R_aᵀ R_b))`` with ``α = (t - t_a) / (t_b - t_a)``.

    Args:
        pose_times_s: (M,) increasing timestamps of the poses, seconds.
        T_world_cam: (M, 4, 4) poses.
        frame_times_s: (F,) frame timestamps, seconds.
        max_gap_s: largest time between a frame and a pose used for it, seconds.

    Returns:
        (F, 4, 4) poses (NaN where there is none) and the (F,) mask of frames with a pose.
    """
    ts = np.asarray(pose_times_s, dtype=np.float64)
    out = np.full((len(frame_times_s), 4, 4), np.nan)
    valid = np.zeros(len(frame_times_s), dtype=bool)
    m = len(ts)
    if m == 0:
        return out, valid
    for k, t in enumerate(np.asarray(frame_times_s, dtype=np.float64)):
        j = int(np.searchsorted(ts, t))  # ts[j - 1] < t <= ts[j]
        if j < m and ts[j] == t:
            out[k], valid[k] = T_world_cam[j], True
            continue
        if 0 < j < m and t - ts[j - 1] <= max_gap_s and ts[j] - t <= max_gap_s:
            Ta, Tb = T_world_cam[j - 1], T_world_cam[j]
            alpha = (t - ts[j - 1]) / (ts[j] - ts[j - 1])
            T = np.eye(4)
            T[:3, :3] = Ta[:3, :3] @ so3_exp(alpha * so3_log(Ta[:3, :3].T @ Tb[:3, :3]))
            T[:3, 3] = (1.0 - alpha) * Ta[:3, 3] + alpha * Tb[:3, 3]
            out[k], valid[k] = T, True
            continue
        near = [i for i in (j - 1, j) if 0 <= i < m]
        i = min(near, key=lambda i: abs(ts[i] - t))
        if abs(ts[i] - t) <= max_gap_s:
            out[k], valid[k] = T_world_cam[i], True
    return out, valid


def _truth_from_annotation(
    path: Path,
    n_frames: int | None = None,
    frame_times_s: Array | None = None,
    skipped: Sequence[str] = (),
) -> Truth:
    """Transitions of an annotation file; with ``n_frames`` and a file annotated from its first frame, also
    the area of every frame (each row's area holds until the next row).

    Rows are keyed by ``frame`` or, for a recording (``frame_times_s`` given), by a first column
    ``timestamp`` (EuRoC's ``#timestamp [ns]``; nanoseconds, or seconds for ``timestamp_s``, ``timestamp [s]``
    or values with a decimal point): each row goes to the nearest frame. Frame numbers count the frames the
    pairing kept, so ``skipped`` (the pairing's notes) makes a frame-keyed annotation of a recording warn.
    Rows may come in any order (they are sorted by frame).

    Raises:
        InputError: no rows, unknown columns, a non-integer frame or time, a time far from every frame, or a
            frame listed twice.
    """
    rows = read_csv(path)
    if not rows:
        raise InputError(path, "annotation file has no rows")
    first = next(iter(rows[0]))
    times = frame_times_s if first.lower().startswith("timestamp") else None
    key = first if times is not None else "frame"
    if key not in rows[0]:
        raise InputError(path, f"missing column(s) frame (has {', '.join(rows[0])})")
    if "to_area" not in rows[0] and "area" not in rows[0]:
        raise InputError(path, f"expected columns {key},area or {key},from_area,to_area")
    if times is not None:
        frame_of = _frames_of_timestamps(path, first, [r[first] for r in rows], times)
    else:
        try:
            frame_of = [int(r["frame"]) for r in rows]
        except ValueError:
            raise InputError(path, "column 'frame' must hold integers") from None
        if skipped and frame_times_s is not None:
            log.warning(
                "%s: frames were skipped while pairing the recording (%s); the frame numbers of the annotation "
                "count the frames that were kept (annotate with a timestamp column to be independent of that)",
                path,
                skipped[0],
            )
    # Rows in frame order (a hand-written file may list them in any order); a frame listed twice is ambiguous.
    order = sorted(range(len(rows)), key=frame_of.__getitem__)
    rows = [rows[k] for k in order]
    frames = [frame_of[k] for k in order]
    twice = sorted({a for a, b in zip(frames, frames[1:], strict=False) if a == b})
    if twice:
        raise InputError(
            path, f"frame {twice[0]} is annotated twice ({len(twice)} frame(s) listed more than once)"
        )
    if "to_area" in rows[0]:
        transitions = [(f, r.get("from_area", ""), r["to_area"]) for f, r in zip(frames, rows, strict=True)]
        return Truth(np.zeros(0), None, None, transitions, source=path)
    areas = [r["area"] for r in rows]
    transitions = [
        (frames[k], areas[k - 1], areas[k]) for k in range(1, len(rows)) if areas[k] != areas[k - 1]
    ]
    frame_areas = None
    if n_frames is not None and frames[0] == 0:
        starts = np.asarray(frames)
        frame_areas = np.asarray(areas)[np.searchsorted(starts, np.arange(n_frames), side="right") - 1]
    return Truth(np.zeros(0), None, None, transitions, frame_areas, source=path)


def read_results(results: str | Path) -> dict[str, Any]:
    """Read what ``run`` wrote: frames.csv, trajectory.tum, local_maps.json (landmarks.ply when present).

    Returns:
        dict with ``frames``, ``timestamps_s``, ``new_area``, ``local_map``, ``event`` ((F,) arrays of the
        ``frames.csv`` columns; ``event`` is empty when the column is absent), ``rows`` (the raw rows), and
        when present ``traj_times_s`` and ``T_world_cam`` (trajectory.tum), ``local_maps``
        (local_maps.json) and ``landmarks`` (landmarks.ply columns).
    """
    results = Path(results)
    if not results.is_dir():
        raise InputError(results, "results folder not found")
    if not (results / "frames.csv").is_file():
        raise InputError(
            results, "empty results folder: frames.csv not found (run `vision-submaps run` first)"
        )
    rows = read_csv(results / "frames.csv", required=("frame", "timestamp_s", "new_area", "local_map"))
    if not rows:
        raise InputError(results / "frames.csv", "no frames")
    out: dict[str, Any] = {
        "frames": np.array([int(r["frame"]) for r in rows]),
        "timestamps_s": np.array([float(r["timestamp_s"]) for r in rows]),
        "new_area": np.array([int(r["new_area"]) for r in rows]),
        "local_map": np.array([int(r["local_map"]) for r in rows]),
        "event": np.array([r.get("event", "") for r in rows], dtype=str),
        "rows": rows,
    }
    traj = results / "trajectory.tum"
    if traj.is_file():
        out["traj_times_s"], out["T_world_cam"] = read_tum(traj)
    if (results / "local_maps.json").is_file():
        out["local_maps"] = read_json(results / "local_maps.json")
    ply = results / "landmarks.ply"
    if ply.is_file():
        from vision_submaps.core.formats import read_ply

        out["landmarks"] = read_ply(ply)
    return out


#: Largest difference between a frame's timestamp in the results and in the truth, seconds.
MAX_TIME_MISMATCH_S = 1e-3

#: States of ``run.json`` of a run that did not process its sequence to the end.
STOPPED_STATES = ("running", "failed", "interrupted")


def _read_run_json(results: Path) -> dict[str, Any]:
    """``run.json`` of a results folder, or {} when there is none (a folder written by other means)."""
    path = results / "run.json"
    return dict(read_json(path)) if path.is_file() else {}


def detector_name(run: dict[str, Any]) -> str | None:
    """The area detector of a run from its ``run.json``: the baseline (``config.method``) or, for the spectral
    method, ``config.areas.detector``; None when ``run.json`` does not say."""
    cfg = run.get("config", {})
    method = cfg.get("method")
    if method is not None and method != "spectral":
        return str(method)
    detector = cfg.get("areas", {}).get("detector")
    return None if detector is None else str(detector)


def _sequence_times(run: dict[str, Any], truth_path: Path) -> tuple[Path, Array] | None:
    """Timestamps of the sequence a run processed (``input`` of ``run.json``), when it is still readable and
    is not the truth's own sequence; None otherwise."""
    if not run.get("input"):
        return None
    src = Path(run["input"])
    if not src.is_dir() or src.resolve() == truth_path.resolve():
        return None
    seq_log = logging.getLogger("vision_submaps.datasets.sequence")
    level = seq_log.level
    seq_log.setLevel(logging.ERROR)  # its pairing notes were shown by the run
    try:
        seq = open_sequence(src)
    except SequenceError:
        return None
    finally:
        seq_log.setLevel(level)
    return src, np.array([f.timestamp_s for f in seq.frames], dtype=np.float64)


def _frame_range(frames: NDArray[np.int64]) -> str:
    return f"{int(frames[0])}–{int(frames[-1])}" if len(frames) else "none"


def _clip_truth(truth: Truth, n_frames: int) -> Truth:
    """The truth of the first ``n_frames`` frames: transitions after them are dropped."""

    def cut(a: Any) -> Any:
        return None if a is None else a[:n_frames]

    return replace(
        truth,
        timestamps_s=truth.timestamps_s[:n_frames],
        positions_m=cut(truth.positions_m),
        T_world_cam=cut(truth.T_world_cam),
        pose_valid=cut(truth.pose_valid),
        frame_areas=cut(truth.frame_areas),
        transitions=[t for t in truth.transitions if t[0] < n_frames],
    )


def _first_time_mismatch(a: NDArray[np.float64], b: NDArray[np.float64]) -> int | None:
    """Index of the first pair of timestamps more than :data:`MAX_TIME_MISMATCH_S` apart, or None."""
    off = np.flatnonzero(np.abs(a - b) > MAX_TIME_MISMATCH_S)
    return int(off[0]) if off.size else None


def match_run_and_truth(
    results: Path, res: dict[str, Any], truth: Truth, truth_path: Path
) -> tuple[Truth, list[str]]:
    """Check that the truth is of the run's sequence and clip it to the frames the run processed.

    The truth must have the frames of the run's sequence: as many frames as the sequence the run read
    (``input`` of ``run.json``, when it is still readable), with the same timestamps (within
    :data:`MAX_TIME_MISMATCH_S`) where both have them, and the processed frames at the same times. A run that
    stopped early (``--max-frames``: fewer frames than its sequence; or state running, failed or interrupted
    in ``run.json``) is scored on its processed frames: the truth is clipped to them and the transitions after
    its last frame are not counted. A run that did not stop early must cover the whole truth.

    Args:
        results: the results folder (for ``run.json`` and messages).
        res: what :func:`read_results` returned for it.
        truth: the truth.
        truth_path: where the truth was read from (``--truth``).

    Returns:
        The truth clipped to the processed frames, and the warnings (one line each) for the report.

    Raises:
        InputError: the truth is of another sequence (frame counts or timestamps differ), or a transition of a
            frame-only annotation lies after the last frame of a run that processed its whole sequence.
    """
    frames = res["frames"]
    last = int(frames.max())
    run = _read_run_json(results)
    state = run.get("state")
    src = _sequence_times(run, truth_path)
    n_true = len(truth.timestamps_s)
    if src is not None and n_true:
        path, times = src
        if len(times) != n_true:
            raise InputError(
                truth.source,
                f"truth has {n_true} frames but the run's sequence {path} has {len(times)}: "
                "give the truth of the sequence the run processed",
            )
        k = _first_time_mismatch(times, truth.timestamps_s)
        if k is not None:
            raise InputError(
                truth.source,
                f"timestamps do not match the run's sequence {path}: frame {k} is at {times[k]:.6f} s there "
                f"and at {truth.timestamps_s[k]:.6f} s in the truth",
            )
    n_seq = len(src[1]) if src is not None else (n_true if n_true else None)
    stopped_why = None
    if state in STOPPED_STATES:
        stopped_why = f"state {state} in run.json"
    elif n_seq is not None and last + 1 < n_seq and (src is not None or _same_path(run, truth_path)):
        stopped_why = f"{len(frames)} of its sequence's {n_seq} frames processed"
    warnings: list[str] = []
    if n_true:
        if last >= n_true:
            raise InputError(
                truth.source,
                f"truth has {n_true} frames but the results have {len(frames)} (up to frame {last})",
            )
        k = _first_time_mismatch(truth.timestamps_s[frames], res["timestamps_s"])
        if k is not None:
            raise InputError(
                truth.source,
                f"timestamps do not match the results: frame {int(frames[k])} is at {res['timestamps_s'][k]:.6f} s "
                f"in the results and {truth.timestamps_s[frames[k]]:.6f} s in the truth",
            )
        if last + 1 < n_true and stopped_why is None:
            raise InputError(
                truth.source,
                f"truth has {n_true} frames but the run processed {len(frames)} (frames {_frame_range(frames)}) "
                "and did not stop early: give the truth of the sequence the run processed",
            )
    else:
        beyond = [t[0] for t in truth.transitions if t[0] > last]
        if beyond and stopped_why is None:
            raise InputError(
                truth.source,
                f"transition at frame {beyond[0]} but the run's last frame is {last} and it did not stop "
                "early: give the annotation of the sequence the run processed",
            )
    if stopped_why is not None:
        n_after = sum(t[0] > last for t in truth.transitions)
        total = f" of {n_seq}" if n_seq is not None else ""
        warnings.append(
            f"the run stopped early ({stopped_why}): scored on frames 0–{last}{total}; "
            f"{n_after} true transition(s) after frame {last} not counted"
        )
        truth = _clip_truth(truth, last + 1)
    return truth, warnings


def _same_path(run: dict[str, Any], truth_path: Path) -> bool:
    """Whether ``run.json`` names the truth's own folder as the run's input."""
    src = run.get("input")
    return isinstance(src, str) and bool(src) and Path(src).resolve() == truth_path.resolve()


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


def evaluate_results(
    results: str | Path,
    truth_path: str | Path,
    cfg: EvaluationConfig = EvaluationConfig(),
    loaded: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate a results folder against the truth (see the module docstring for the definitions).

    The truth is checked against the run and clipped to its processed frames (:func:`match_run_and_truth`).
    Trajectory and landmark partition are scored on the frames with a true pose; the transitions on every
    frame the area annotation covers, with the travel across frames without a true pose measured along the
    estimated path (:func:`travel_along_truth`).

    Args:
        results: the results folder of ``run``.
        truth_path: a truth source (see :func:`read_truth`).
        cfg: tolerances.
        loaded: what :func:`read_results` returned for ``results``, when the caller has read it already.

    Returns:
        A JSON-ready dict: ``results``, ``truth``, ``detector``, ``n_frames``, ``n_local_maps``,
        ``warnings`` (one line each: a run that stopped early, partial ground truth), ``recognitions``,
        ``decisions``, ``transitions`` (:func:`match_transitions`), and when there are true poses
        ``split_positions_m``, ``pose_coverage`` and ``trajectory`` (:func:`trajectory_errors`), and with true
        landmarks ``partition`` (:func:`partition_scores`).

    Raises:
        InputError: truth or results missing, truth of another sequence (frame counts or timestamps differ),
            no true poses and no tolerance in frames.
    """
    results = Path(results)
    truth_path = Path(truth_path)
    res = loaded if loaded is not None else read_results(results)
    truth, warnings = match_run_and_truth(results, res, read_truth(truth_path), truth_path)
    frames = res["frames"]
    # A recognition (a map created at a recent split identified as a closed map of the same place) changes
    # the active map but not the area: it is not a detected transition.
    changed = res["new_area"] == 1
    is_recognition = res["event"] == RECOGNISED_EVENT
    recognised = frames[changed & is_recognition].astype(np.int64)
    detected = frames[changed & ~is_recognition]
    # A split is decided once its evidence has persisted; the detector dates the entry into the new area
    # earlier (edge field ``entered_frame``). The dated frame is the detected area change.
    edges = res.get("local_maps", {}).get("edges", [])
    dated = {int(e["frame"]): int(e.get("entered_frame", e["frame"])) for e in edges}
    decided = detected
    detected = np.array([dated.get(int(f), int(f)) for f in decided], dtype=np.int64)
    true_frames = np.array([t[0] for t in truth.transitions], dtype=np.int64)
    # Each trajectory pose belongs to the frame with its timestamp.
    traj_frames = None
    if "T_world_cam" in res:
        idx = np.clip(np.searchsorted(res["timestamps_s"], res["traj_times_s"]), 0, len(frames) - 1)
        traj_frames = frames[idx].astype(np.int64)
    est_pos = None
    if truth.positions_m is not None and traj_frames is not None:
        est_pos = np.full((len(truth.positions_m), 3), np.nan)
        est_pos[traj_frames] = res["T_world_cam"][:, :3, 3]
    travelled = travel_along_truth(truth, est_pos)
    report: dict[str, Any] = {
        "results": str(results),
        "truth": str(truth.source),
        "detector": detector_name(_read_run_json(results)),
        "n_frames": int(len(frames)),
        "n_local_maps": int(len(np.unique(res["local_map"]))),
        "warnings": warnings,
        "recognitions": recognised.tolist(),
        "decisions": [
            {"decided_frame": int(a), "entered_frame": int(b)} for a, b in zip(decided, detected, strict=True)
        ],
        "transitions": match_transitions(detected, true_frames, travelled, cfg, truth.source),
    }
    for entry, (_, a, b) in zip(report["transitions"]["per_transition"], truth.transitions, strict=True):
        entry["from_area"], entry["to_area"] = a, b
    if truth.positions_m is None:
        return report
    has_pose = truth.has_pose
    covered = frames[has_pose[frames]].astype(np.int64)
    report["pose_coverage"] = {"frames": int(len(covered)), "first": None, "last": None}
    if len(covered) < len(frames):
        if len(covered) == 0:
            raise InputError(truth.source, "no processed frame has a ground-truth pose")
        report["pose_coverage"].update(first=int(covered[0]), last=int(covered[-1]))
        warnings.append(
            f"ground truth covers frames {_frame_range(covered)} ({len(covered)} of {len(frames)}): trajectory "
            "and landmarks scored on those, transitions on all frames"
        )
    report["split_positions_m"] = [
        {"frame": int(d), "position_m": truth.positions_m[int(d)].tolist()}
        for d in detected
        if int(d) < len(truth.positions_m) and has_pose[int(d)]
    ]
    if truth.T_world_cam is None or traj_frames is None:
        return report
    keep = has_pose[traj_frames]
    est_T, true_T = res["T_world_cam"][keep], truth.T_world_cam[traj_frames[keep]]
    if len(est_T) == 0:
        return report
    report["trajectory"] = trajectory_errors(est_T, true_T, cfg.rpe_delta_frames, traj_frames[keep])
    if truth.landmark_positions_m is not None and "landmarks" in res and truth.landmark_areas is not None:
        lm = res["landmarks"]
        # The run's world frame is its first camera: bring landmarks into the truth's world frame by the first
        # pose with a true pose.
        T_true_run = true_T[0] @ se3_inverse(est_T[0])
        P = np.column_stack([lm["x"], lm["y"], lm["z"]])
        P = P @ T_true_run[:3, :3].T + T_true_run[:3, 3]
        report["partition"] = partition_scores(
            P,
            np.asarray(lm["local_map"], dtype=np.int64),
            truth.landmark_positions_m,
            truth.landmark_areas,
            cfg.landmark_match_radius_m,
        )
    return report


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
