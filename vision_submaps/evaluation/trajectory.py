"""Trajectory scores and the poses they compare: ATE after rigid alignment, RPE, poses at the frame times.

**ATE** is the RMSE of camera centres after the rigid (SE(3), no scale: stereo fixes the scale) Umeyama
alignment of the estimate to the truth; **RPE** is the RMSE of the relative translation (and rotation) error
over the pairs of scored frames ``delta`` frames apart. A recording's ground truth comes at its own rate: its
poses are interpolated at the frame times (:func:`associate_poses`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.geometry import se3_inverse, so3_exp, so3_log

Array = NDArray[np.float64]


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
