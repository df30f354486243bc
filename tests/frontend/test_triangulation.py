"""Triangulation and covariance: inverse of the projection, Jacobian vs finite differences, NEES under pixel
noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.frontend.triangulation import (
    backprojection_jacobian,
    triangulate,
    triangulation_covariance,
)

W, H = 640, 480
CAM = StereoCamera(
    fx_px=500.0, fy_px=500.0, cx_px=319.5, cy_px=239.5, baseline_m=0.12, width_px=W, height_px=H
)
K = np.array([[CAM.fx_px, 0, CAM.cx_px], [0, CAM.fy_px, CAM.cy_px], [0, 0, 1.0]])


def project(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return (points @ K.T)[:, :2] / points[:, 2:3]


def test_triangulate_inverts_projection() -> None:
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-2, 2, 50), rng.uniform(-1, 1, 50), rng.uniform(1, 20, 50)]
    uv = project(pts)
    d = CAM.fx_px * CAM.baseline_m / pts[:, 2]
    np.testing.assert_allclose(triangulate(uv, d, CAM), pts, rtol=1e-12, atol=1e-12)


def test_jacobian_matches_central_differences() -> None:
    cam = replace(CAM, fy_px=480.0)  # fx != fy exercises the aspect term
    rng = np.random.default_rng(1)
    uv = np.c_[rng.uniform(0, W, 20), rng.uniform(0, H, 20)]
    d = rng.uniform(2, 80, 20)
    jac = backprojection_jacobian(uv, d, cam)
    eps = 1e-4
    for k in range(3):
        dp, dm = np.zeros(3), np.zeros(3)
        dp[k], dm[k] = eps, -eps
        fp = triangulate(uv + dp[:2], d + dp[2], cam)
        fm = triangulate(uv + dm[:2], d + dm[2], cam)
        np.testing.assert_allclose(jac[:, :, k], (fp - fm) / (2 * eps), rtol=1e-7, atol=1e-10)


def test_covariance_is_spd_and_consistent_under_pixel_noise() -> None:
    """NEES of points triangulated from noisy (u, v, d) has mean ≈ 3 with the propagated covariance."""
    rng = np.random.default_rng(2)
    n = 4000
    pts = np.c_[rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(2, 6, n)]
    uv = project(pts)
    d = CAM.fx_px * CAM.baseline_m / pts[:, 2]
    su, sv, sd = 0.3, 0.4, 0.2
    uvn = uv + rng.normal(0, 1, (n, 2)) * [su, sv]
    dn = d + rng.normal(0, sd, n)
    est = triangulate(uvn, dn, CAM)
    cov = triangulation_covariance(uvn, dn, CAM, su, sv, sd)
    np.testing.assert_allclose(cov, np.transpose(cov, (0, 2, 1)))
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    err = est - pts
    nees = np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err)
    assert abs(np.mean(nees) - 3.0) < 0.15
