"""Triangulation of stereo matches on a rectified rig, its Jacobian and the first-order point covariance.

Stereo back-projection into the rectified left camera frame (paper Sec. IV):

    X = (u - cx) b / d,   Y = (v - cy) (fx / fy) b / d,   Z = fx b / d                (stereo back-projection)

with ``(u, v)`` the left centre, ``d = u_left - u_right`` the disparity, ``fx, fy, cx, cy`` the rectified left
intrinsics and ``b`` the baseline. The 3x3 point covariance is ``J diag(σ_u², σ_v², σ_d²) J^T`` with ``J`` the
Jacobian of the back-projection with respect to ``(u, v, d)`` (:func:`backprojection_jacobian`). All float64.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera


def triangulate(
    center_px: NDArray[np.float64], disparity_px: NDArray[np.float64], cam: StereoCamera
) -> NDArray[np.float64]:
    """Stereo back-projection of left pixels with disparities into the rectified left camera frame.

    Args:
        center_px: (N, 2) left image points (u, v), pixels.
        disparity_px: (N,) disparities u_left - u_right (> 0), pixels.
        cam: rectified intrinsics and baseline.

    Returns:
        (N, 3) float64 points (X, Y, Z), metres, left camera frame (x right, y down, z forward).
    """
    uv = np.asarray(center_px, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(disparity_px, dtype=np.float64).reshape(-1)
    bd = cam.baseline_m / d
    return np.stack(
        [(uv[:, 0] - cam.cx_px) * bd, (uv[:, 1] - cam.cy_px) * (cam.fx_px / cam.fy_px) * bd, cam.fx_px * bd],
        axis=1,
    )


def backprojection_jacobian(
    center_px: NDArray[np.float64], disparity_px: NDArray[np.float64], cam: StereoCamera
) -> NDArray[np.float64]:
    """Jacobian of :func:`triangulate` with respect to (u, v, d).

    Returns:
        (N, 3, 3) float64, rows (X, Y, Z), columns (u, v, d), metres per pixel.
    """
    uv = np.asarray(center_px, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(disparity_px, dtype=np.float64).reshape(-1)
    b, r = cam.baseline_m, cam.fx_px / cam.fy_px
    jac = np.zeros((d.shape[0], 3, 3))
    jac[:, 0, 0] = b / d
    jac[:, 0, 2] = -(uv[:, 0] - cam.cx_px) * b / d**2
    jac[:, 1, 1] = r * b / d
    jac[:, 1, 2] = -(uv[:, 1] - cam.cy_px) * r * b / d**2
    jac[:, 2, 2] = -cam.fx_px * b / d**2
    return jac


def triangulation_covariance(
    center_px: NDArray[np.float64],
    disparity_px: NDArray[np.float64],
    cam: StereoCamera,
    sigma_u_px: float,
    sigma_v_px: float,
    sigma_d_px: float,
) -> NDArray[np.float64]:
    """First-order covariance ``J diag(σ_u², σ_v², σ_d²) J^T`` of triangulated points; (N, 3, 3), m²."""
    jac = backprojection_jacobian(center_px, disparity_px, cam)
    pix = np.diag([sigma_u_px**2, sigma_v_px**2, sigma_d_px**2])
    cov = jac @ pix @ np.transpose(jac, (0, 2, 1))
    return 0.5 * (cov + np.transpose(cov, (0, 2, 1)))
