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
      ``delta`` frames.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

from .errors import InputError
from .formats import read_csv, read_json, read_tum
from .geometry import se3_inverse, so3_log
from .rig import StereoRig, read_rig
from .topology import RECOGNISED_EVENT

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
    """

    timestamps_s: Array
    positions_m: Array | None
    T_world_cam: Array | None
    transitions: list[tuple[int, str, str]]
    frame_areas: NDArray[np.str_] | None = None
    landmark_positions_m: Array | None = None
    landmark_areas: NDArray[np.str_] | None = None
    source: Path = field(default_factory=Path)

    @property
    def travelled_m(self) -> Array | None:
        """(F,) cumulative distance travelled along the true path, metres."""
        if self.positions_m is None:
            return None
        steps = np.linalg.norm(np.diff(self.positions_m, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])


# ---------------------------------------------------------------------- transitions


def match_transitions(
    detected: NDArray[np.int64],
    true: NDArray[np.int64],
    travelled_m: Array | None,
    cfg: EvaluationConfig = EvaluationConfig(),
) -> dict[str, Any]:
    """Match detected to true transition frames one-to-one (nearest pairs first) within the tolerance.

    Args:
        detected: (D,) frame indices of detected transitions.
        true: (T,) frame indices of true transitions.
        travelled_m: (F,) distance travelled at each frame (metres), or None to use frames.
        cfg: tolerances.

    Returns:
        dict with ``per_transition`` (one entry per true transition: detected frame or None, error in frames
        and metres (detected minus true, positive = late)), ``precision``, ``recall``, ``f1``,
        ``false_splits`` (frames), ``missed`` (frames), ``median_abs_error_m``, ``mean_abs_error_m``,
        ``mean_abs_error_frames``.
    """
    detected = np.asarray(detected, dtype=np.int64)
    true = np.asarray(true, dtype=np.int64)
    use_frames = travelled_m is None or cfg.tolerance_frames is not None
    if use_frames and cfg.tolerance_frames is None:
        raise InputError(Path("<truth>"), "no true poses to measure travel: give a tolerance in frames")

    def dist(d: int, t: int) -> float:
        if use_frames:
            return float(abs(d - t))
        assert travelled_m is not None
        n = len(travelled_m) - 1
        return float(abs(travelled_m[min(d, n)] - travelled_m[min(t, n)]))

    tol = float(cfg.tolerance_frames) if use_frames else cfg.tolerance_m  # type: ignore[arg-type]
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
        "tolerance": {"frames": int(tol)} if use_frames else {"metres": tol},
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


def trajectory_errors(est_T: Array, true_T: Array, delta: int = 10) -> dict[str, float]:
    """ATE RMSE after rigid alignment and RPE (translation RMSE, rotation RMSE in degrees) over ``delta`` frames.

    Args:
        est_T: (N, 4, 4) estimated poses T_world_cam.
        true_T: (N, 4, 4) true poses of the same frames.
        delta: frame offset of the relative errors.
    """
    A = umeyama_alignment(est_T[:, :3, 3], true_T[:, :3, 3])
    aligned = (est_T[:, :3, 3] @ A[:3, :3].T) + A[:3, 3]
    ate = float(np.sqrt(np.mean(np.sum((aligned - true_T[:, :3, 3]) ** 2, axis=1))))
    t_err, r_err = [], []
    for k in range(len(est_T) - delta):
        rel_e = se3_inverse(est_T[k]) @ est_T[k + delta]
        rel_t = se3_inverse(true_T[k]) @ true_T[k + delta]
        E = se3_inverse(rel_t) @ rel_e
        t_err.append(float(np.linalg.norm(E[:3, 3])))
        r_err.append(float(np.degrees(np.linalg.norm(so3_log(E[:3, :3])))))
    length = float(np.sum(np.linalg.norm(np.diff(true_T[:, :3, 3], axis=0), axis=1)))
    return {
        "ate_rmse_m": ate,
        "ate_percent_of_travel": 100.0 * ate / length if length > 0 else float("nan"),
        "rpe_trans_rmse_m": float(np.sqrt(np.mean(np.square(t_err)))) if t_err else float("nan"),
        "rpe_rot_rmse_deg": float(np.sqrt(np.mean(np.square(r_err)))) if r_err else float("nan"),
        "rpe_delta_frames": delta,
        "travelled_m": length,
        "n_poses": int(len(est_T)),
    }


# ---------------------------------------------------------------------- landmark partitions


def partition_scores(
    est_positions_m: Array,
    est_labels: NDArray[np.int64],
    true_positions_m: Array,
    true_areas: NDArray[np.str_],
    radius_m: float,
) -> dict[str, Any]:
    """Adjusted Rand index and NMI of the landmarks' local maps against the true areas.

    Each estimated landmark (already in the truth's world frame) takes the area of the nearest true landmark
    within ``radius_m``; landmarks with none are left out and counted.
    """
    from scipy.spatial import cKDTree

    if len(est_positions_m) == 0 or len(true_positions_m) == 0:
        return {"ari": None, "nmi": None, "n_scored": 0, "n_unmatched": int(len(est_positions_m))}
    dist, idx = cKDTree(true_positions_m).query(est_positions_m, distance_upper_bound=radius_m)
    ok = np.isfinite(dist)
    if ok.sum() < 2:
        return {"ari": None, "nmi": None, "n_scored": int(ok.sum()), "n_unmatched": int((~ok).sum())}
    truth = true_areas[idx[ok]]
    pred = est_labels[ok]
    return {
        "ari": float(adjusted_rand_score(truth, pred)),
        "nmi": float(normalized_mutual_info_score(truth, pred)),
        "n_scored": int(ok.sum()),
        "n_unmatched": int((~ok).sum()),
    }


# ---------------------------------------------------------------------- reading truth and results


def read_truth(path: str | Path) -> Truth:
    """Truth from a sequence folder or from an annotation file.

    * A sequence in the project's layout: everything in its ``groundtruth/`` folder.
    * A recording in another layout :func:`vision_submaps.sequence.open_sequence` reads (EuRoC/ASL, KITTI):
      the camera poses from its own ground truth (the nearest pose within 50 ms of each frame, turned from the
      raw into the rectified left camera, whose poses ``trajectory.tum`` holds) and the areas
      from an annotation file ``areas.csv`` in the sequence folder (as ``vision-submaps generate --layout
      euroc`` writes it).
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

    The poses are those of the rectified left camera (the camera of the run's ``trajectory.tum``).
    """
    from .errors import SequenceError
    from .sequence import open_sequence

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
    areas = _truth_from_annotation(ann, n_frames=times.size)
    frame_areas = areas.frame_areas
    if seq.groundtruth is None:
        return Truth(times, None, None, areas.transitions, frame_areas, source=ann)
    gt = seq.groundtruth
    ts, m = gt.timestamps_s, len(gt.timestamps_s)
    j = np.searchsorted(ts, times)
    lo, hi = np.clip(j - 1, 0, m - 1), np.clip(j, 0, m - 1)
    take = np.where(np.abs(ts[lo] - times) <= np.abs(ts[hi] - times), lo, hi)
    gap = np.abs(gt.timestamps_s[take] - times)
    if np.any(gap > MAX_POSE_GAP_S):
        k = int(np.argmax(gap))
        raise InputError(
            gt.source,
            f"no ground-truth pose within {1e3 * MAX_POSE_GAP_S:.0f} ms of frame {k} ({times[k]:.6f} s); "
            f"the nearest is {gap[k]:.3f} s away",
        )
    poses = _rectified_left(gt.T_world_cam[take], seq.rig)
    return Truth(times, poses[:, :3, 3].copy(), poses, areas.transitions, frame_areas, source=ann)


def _truth_from_annotation(path: Path, n_frames: int | None = None) -> Truth:
    """Transitions of an annotation file; with ``n_frames`` and a ``frame,area`` file annotated from frame 0,
    also the area of every frame (each row's area holds until the next row).

    Rows may come in any order (they are sorted by frame).

    Raises:
        InputError: no rows, unknown columns, a non-integer frame, or a frame listed twice.
    """
    rows = read_csv(path, required=("frame",))
    if not rows:
        raise InputError(path, "annotation file has no rows")
    if "to_area" not in rows[0] and "area" not in rows[0]:
        raise InputError(path, "expected columns frame,area or frame,from_area,to_area")
    try:
        frame_of = [int(r["frame"]) for r in rows]
    except ValueError:
        raise InputError(path, "column 'frame' must hold integers") from None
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
        from .formats import read_ply

        out["landmarks"] = read_ply(ply)
    return out


def evaluate_results(
    results: str | Path,
    truth_path: str | Path,
    cfg: EvaluationConfig = EvaluationConfig(),
    loaded: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate a results folder against the truth (see the module docstring for the definitions).

    Args:
        results: the results folder of ``run``.
        truth_path: a truth source (see :func:`read_truth`).
        cfg: tolerances.
        loaded: what :func:`read_results` returned for ``results``, when the caller has read it already.

    Raises:
        InputError: truth or results missing, different numbers of frames, mismatched timestamps.
    """
    res = loaded if loaded is not None else read_results(results)
    truth = read_truth(truth_path)
    frames = res["frames"]
    n_true_frames = len(truth.timestamps_s)
    if n_true_frames:
        if int(frames.max()) >= n_true_frames or len(frames) > n_true_frames:
            raise InputError(
                truth.source,
                f"truth has {n_true_frames} frames but the results have {len(frames)} (up to frame {int(frames.max())})",
            )
        dt = np.abs(truth.timestamps_s[frames] - res["timestamps_s"])
        if np.max(dt) > 1e-3:
            k = int(np.argmax(dt))
            raise InputError(
                truth.source,
                f"timestamps do not match the results: frame {int(frames[k])} is at {res['timestamps_s'][k]:.6f} s in the "
                f"results and {truth.timestamps_s[frames[k]]:.6f} s in the truth",
            )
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
    travelled = truth.travelled_m
    report: dict[str, Any] = {
        "results": str(results),
        "truth": str(truth.source),
        "n_frames": int(len(frames)),
        "n_local_maps": int(len(np.unique(res["local_map"]))),
        "recognitions": recognised.tolist(),
        "decisions": [
            {"decided_frame": int(a), "entered_frame": int(b)} for a, b in zip(decided, detected, strict=True)
        ],
        "transitions": match_transitions(
            detected, np.array([t[0] for t in truth.transitions], dtype=np.int64), travelled, cfg
        ),
    }
    for entry, (_, a, b) in zip(report["transitions"]["per_transition"], truth.transitions, strict=True):
        entry["from_area"], entry["to_area"] = a, b
    if truth.positions_m is not None:
        report["split_positions_m"] = [
            {"frame": int(d), "position_m": truth.positions_m[int(d)].tolist()}
            for d in detected
            if int(d) < len(truth.positions_m)
        ]
    if truth.T_world_cam is not None and "T_world_cam" in res:
        idx = np.searchsorted(res["timestamps_s"], res["traj_times_s"])
        idx = np.clip(idx, 0, len(frames) - 1)
        true_T = truth.T_world_cam[frames[idx]]
        report["trajectory"] = trajectory_errors(res["T_world_cam"], true_T, cfg.rpe_delta_frames)
        if truth.landmark_positions_m is not None and "landmarks" in res and truth.landmark_areas is not None:
            lm = res["landmarks"]
            # The run's world frame is its first camera: bring landmarks into the truth's world frame.
            T_true_run = true_T[0] @ se3_inverse(res["T_world_cam"][0])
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
