"""Figures of merit of a stereo calibration: corner coverage, rectified epipolar error, extrinsic std.

They go into :class:`~vision_submaps.calibration.types.StereoCalibrationResult` and the report: the coverage says
where the distortion is constrained by corners and where it is extrapolated, the rectified ``|y_left - y_right|``
of corresponding corners measures the rig directly, and the Gauss-Newton standard deviations of ``R``/``T`` say
how well the views determine the extrinsics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration.types import Coverage
from vision_submaps.camera.rig import StereoRig

Array = NDArray[np.float64]


def stereo_extrinsic_std(
    obj: list[Array],
    img_l: list[Array],
    img_r: list[Array],
    cams: tuple[Array, Array, Array, Array],
    R: Array,
    T: Array,
    rvecs: Sequence[Array],
    tvecs: Sequence[Array],
) -> dict[str, float]:
    """Standard deviations of the stereo extrinsics with the intrinsics held fixed.

    Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` over the parameters (rotation vector and translation of the
    right-from-left transform, plus each view's left-camera board pose), with the analytic Jacobians of
    ``cv2.projectPoints`` chained through ``cv2.composeRT``; ``sigma^2`` is the residual variance.
    """
    K1, D1, K2, D2 = cams
    r_rl = cv2.Rodrigues(R)[0].ravel()
    t_rl = T.ravel()
    n_views = len(obj)
    n_par = 6 + 6 * n_views
    rows: list[Array] = []
    res: list[Array] = []
    for v in range(n_views):
        rv, tv = np.asarray(rvecs[v], np.float64).ravel(), np.asarray(tvecs[v], np.float64).ravel()
        p_l, J_l = cv2.projectPoints(obj[v], rv, tv, K1, D1)
        r3, t3, dr3dr1, dr3dt1, dr3dr2, dr3dt2, dt3dr1, dt3dt1, dt3dr2, dt3dt2 = cv2.composeRT(
            rv, tv, r_rl, t_rl
        )
        p_r, J_r = cv2.projectPoints(obj[v], r3, t3, K2, D2)
        n = obj[v].shape[0]
        block_l = np.zeros((2 * n, n_par))
        block_l[:, 6 + 6 * v : 9 + 6 * v] = J_l[:, 0:3]
        block_l[:, 9 + 6 * v : 12 + 6 * v] = J_l[:, 3:6]
        Jr_r, Jr_t = J_r[:, 0:3], J_r[:, 3:6]
        block_r = np.zeros((2 * n, n_par))
        block_r[:, 0:3] = Jr_r @ dr3dr2 + Jr_t @ dt3dr2
        block_r[:, 3:6] = Jr_r @ dr3dt2 + Jr_t @ dt3dt2
        block_r[:, 6 + 6 * v : 9 + 6 * v] = Jr_r @ dr3dr1 + Jr_t @ dt3dr1
        block_r[:, 9 + 6 * v : 12 + 6 * v] = Jr_r @ dr3dt1 + Jr_t @ dt3dt1
        rows += [block_l, block_r]
        res += [(p_l.reshape(-1, 2) - img_l[v]).ravel(), (p_r.reshape(-1, 2) - img_r[v]).ravel()]
    J = np.vstack(rows)
    r = np.concatenate(res)
    dof = max(r.size - n_par, 1)
    sigma2 = float(r @ r) / dof
    try:
        cov = sigma2 * np.linalg.inv(J.T @ J)[:6, :6]
    except np.linalg.LinAlgError:
        return {}
    s = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    g = t_rl / np.linalg.norm(t_rl)
    baseline_std = float(np.sqrt(max(g @ cov[3:6, 3:6] @ g, 0.0)))
    return {
        "rx_deg": math.degrees(s[0]),
        "ry_deg": math.degrees(s[1]),
        "rz_deg": math.degrees(s[2]),
        "tx_m": float(s[3]),
        "ty_m": float(s[4]),
        "tz_m": float(s[5]),
        "baseline_m": baseline_std,
    }


def coverage(points_px: Array, image_size: tuple[int, int], grid: tuple[int, int] = (8, 6)) -> Coverage:
    """Corner coverage of an image: occupied grid cells and convex-hull area fraction.

    Args:
        points_px: (M, 2) corner positions, pixels.
        image_size: (width, height), pixels.
        grid: cells (x, y).
    """
    w, h = image_size
    gx, gy = grid
    counts = np.zeros((gy, gx), dtype=np.int64)
    if points_px.size == 0:
        return Coverage(0.0, 0.0, 0.0, counts)
    cx = np.clip((points_px[:, 0] + 0.5) * gx / w, 0, gx - 1e-9).astype(int)
    cy = np.clip((points_px[:, 1] + 0.5) * gy / h, 0, gy - 1e-9).astype(int)
    np.add.at(counts, (cy, cx), 1)
    hull_area = 0.0
    if points_px.shape[0] >= 3:
        hull = cv2.convexHull(points_px.astype(np.float32))
        hull_area = float(cv2.contourArea(hull))
    border = np.ones_like(counts, dtype=bool)
    border[1:-1, 1:-1] = False
    occupied = counts > 0
    return Coverage(float(occupied.mean()), float(occupied[border].mean()), hull_area / float(w * h), counts)


def rectified_epipolar_errors(rig: StereoRig, points_left_px: Array, points_right_px: Array) -> Array:
    """Rectified vertical disparity ``|y_left - y_right|`` of corresponding raw points, pixels.

    Args:
        rig: the rig (its rectification, :meth:`StereoRig.rectify_points`).
        points_left_px: (N, 2) raw left image points, pixels.
        points_right_px: (N, 2) the corresponding raw right image points, pixels.

    Returns:
        (N,) float64 absolute row differences after rectification, pixels.
    """
    if points_left_px.shape[0] == 0:
        return np.zeros(0)
    yl = rig.rectify_points(points_left_px, "left")[:, 1]
    yr = rig.rectify_points(points_right_px, "right")[:, 1]
    return np.abs(np.asarray(yl, np.float64) - np.asarray(yr, np.float64))
