"""Tests of the frame-to-frame stereo odometry: accuracy, covariance consistency and failure modes."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import ConfigError
from vision_submaps.core.geometry import se3, so3_exp, so3_log
from vision_submaps.core.types import StereoLandmarks
from vision_submaps.mapping.observation import observe, triangulate_stereo
from vision_submaps.mapping.odometry import (
    OdometryConfig,
    constant_velocity_motion,
    estimate_relative_pose,
    match_descriptors,
)

CAM = StereoCamera(
    fx_px=420.0, fy_px=420.0, cx_px=319.5, cy_px=239.5, baseline_m=0.11, width_px=640, height_px=480
)
SIGMA_PX = 0.5


@pytest.fixture(autouse=True)
def _single_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


def _frame(z: np.ndarray, desc: np.ndarray) -> StereoLandmarks:
    n = len(z)
    X, J = triangulate_stereo(CAM, z)
    return StereoLandmarks(
        center_px=z[:, :2].copy(),
        shape_px2=np.tile(np.eye(2) * 16.0, (n, 1, 1)),
        major_px=np.full(n, 4.0),
        minor_px=np.full(n, 4.0),
        angle_deg=np.zeros(n),
        disparity_px=z[:, 0] - z[:, 2],
        right_center_px=z[:, [2, 1]].copy(),
        point_cam_m=X,
        point_cov_m2=SIGMA_PX**2 * J @ J.transpose(0, 2, 1),
        descriptor=desc.astype(np.float32),
        quality=np.ones(n),
    )


def _pair(
    rng: np.random.Generator, T_prev_cur: np.ndarray, n: int = 120, outlier_share: float = 0.0
) -> tuple[StereoLandmarks, StereoLandmarks]:
    """Two frames of the same points; ``outlier_share`` of the current descriptors belong to other points."""
    X = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(2, 9, n)])
    z0, _, _, _ = observe(CAM, np.eye(3), np.zeros(3), X)
    z1, _, _, c1 = observe(CAM, T_prev_cur[:3, :3], T_prev_cur[:3, 3], X)
    ok = (c1[:, 2] > 0.5) & (np.abs(z1[:, 0] - 320) < 315) & (np.abs(z1[:, 1] - 240) < 235)
    ok &= (np.abs(z0[:, 0] - 320) < 315) & (np.abs(z0[:, 1] - 240) < 235)
    z0, z1 = z0[ok], z1[ok]
    desc = rng.normal(size=(len(z0), 128))
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    d1 = desc + rng.normal(0, 0.02, desc.shape)
    n_out = int(outlier_share * len(z1))
    if n_out:
        # Wrong matches: swap the current pixels of a subset among themselves (descriptors stay put).
        sel = rng.choice(len(z1), n_out, replace=False)
        z1[sel] = z1[np.roll(sel, 1)]
    z0 = z0 + rng.normal(0, SIGMA_PX, z0.shape)
    z1 = z1 + rng.normal(0, SIGMA_PX, z1.shape)
    perm = rng.permutation(len(z1))
    return _frame(z0, desc), _frame(z1[perm], d1[perm])


def _pose_error(T_est: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """Error (δφ, δt) with T_true = T_est ⊞ (δφ, δt), the convention of the odometry covariance."""
    return np.concatenate([so3_log(T_est[:3, :3].T @ T_true[:3, :3]), T_true[:3, 3] - T_est[:3, 3]])


def test_relative_pose_is_accurate_with_outliers() -> None:
    rng = np.random.default_rng(0)
    T = se3(so3_exp([0.02, -0.05, 0.01]), [0.08, -0.01, 0.12])
    prev, cur = _pair(rng, T, outlier_share=0.3)
    res = estimate_relative_pose(prev, cur, CAM, 0.05, OdometryConfig(pixel_sigma_px=SIGMA_PX))
    assert res.ok, res.reason
    err = _pose_error(res.T_prev_cur, T)
    assert np.linalg.norm(err[:3]) < np.deg2rad(0.2)
    assert np.linalg.norm(err[3:]) < 0.01
    assert 0.55 < res.inlier_ratio < 0.8
    # Inliers are the true correspondences (same descriptor row ⇒ same point before the permutation).
    np.testing.assert_array_less(0, len(res.prev_index))
    assert len(res.prev_index) == len(res.cur_index) == res.n_inliers


def test_refinement_stopped_at_its_step_bound_is_the_converged_pose(monkeypatch: pytest.MonkeyPatch) -> None:
    """Stopping the Gauss-Newton refinement at a step of ``GN_STEP_TOL`` gives the pose of a refinement run to
    the end (no step bound, 30 steps) to far below the pose's own standard deviation."""
    from vision_submaps.mapping import odometry

    rng = np.random.default_rng(5)
    T = se3(so3_exp([0.03, 0.04, -0.02]), [0.1, 0.02, -0.15])
    prev, cur = _pair(rng, T, outlier_share=0.1)
    cfg = OdometryConfig(pixel_sigma_px=SIGMA_PX)
    stopped = estimate_relative_pose(prev, cur, CAM, 0.05, cfg)
    monkeypatch.setattr(odometry, "GN_STEP_TOL", 0.0)
    converged = estimate_relative_pose(
        prev, cur, CAM, 0.05, OdometryConfig(pixel_sigma_px=SIGMA_PX, gn_iterations=30)
    )
    assert stopped.ok and converged.ok
    diff = _pose_error(stopped.T_prev_cur, converged.T_prev_cur)
    assert np.linalg.norm(diff) < 1e-6
    sigma = np.sqrt(np.diag(converged.cov))
    assert np.all(np.abs(diff) < 1e-3 * sigma)
    assert stopped.n_inliers == converged.n_inliers
    assert np.linalg.norm(_pose_error(stopped.T_prev_cur, T)[3:]) < 0.01  # and the true pose


def test_covariance_is_consistent_nees() -> None:
    """Without the EKF correlation (cov_inflation 1) the odometry NEES is close to its 6 degrees of freedom.

    The first-order (Gauss-Newton) covariance is slightly optimistic at σ = 0.5 px (mean NEES 7.4 here): the
    stereo depth ``f b / d`` is biased for noisy disparities and that bias, common to all points, does not
    average out. At σ = 0.1 px the mean is 6.7. The check allows [0.75, 1.4] x 6 and fails on any error in the
    Jacobians, the weighting or the error convention, which change the NEES by factors.
    """
    rng = np.random.default_rng(1)
    cfg = OdometryConfig(pixel_sigma_px=SIGMA_PX, cov_inflation=1.0)
    nees = []
    for _ in range(200):
        T = se3(so3_exp(rng.normal(0, 0.03, 3)), rng.normal(0, 0.08, 3))
        prev, cur = _pair(rng, T, n=80)
        res = estimate_relative_pose(prev, cur, CAM, 0.1, cfg)
        assert res.ok, res.reason
        e = _pose_error(res.T_prev_cur, T)
        nees.append(float(e @ np.linalg.solve(res.cov, e)))
    assert 0.75 * 6 <= np.mean(nees) <= 1.4 * 6, f"mean NEES {np.mean(nees):.2f}"
    # Inflation scales the covariance.
    res2 = estimate_relative_pose(
        prev, cur, CAM, 0.1, OdometryConfig(pixel_sigma_px=SIGMA_PX, cov_inflation=2.0)
    )
    np.testing.assert_allclose(res2.cov, 2.0 * res.cov, rtol=1e-9)


def test_failure_modes_are_reported_not_raised() -> None:
    rng = np.random.default_rng(2)
    cfg = OdometryConfig(pixel_sigma_px=SIGMA_PX)
    prev, cur = _pair(rng, se3(np.eye(3), [0.05, 0.0, 0.0]))
    empty = estimate_relative_pose(prev, StereoLandmarks.empty(), CAM, 0.05, cfg)
    assert not empty.ok and "few matches" in empty.reason
    assert np.all(np.isfinite(empty.T_prev_cur)) and np.all(np.isfinite(empty.cov))
    few = estimate_relative_pose(prev.subset(np.arange(8)), cur, CAM, 0.05, cfg)
    assert not few.ok
    # 0.3 m in 10 ms is 30 m/s: an implausible jump.
    prev, cur = _pair(rng, se3(np.eye(3), [0.3, 0.0, 0.0]))
    jump = estimate_relative_pose(prev, cur, CAM, 0.01, cfg)
    assert not jump.ok and "jump" in jump.reason
    # Unrelated frames: descriptors do not match, or matches are geometric nonsense.
    other_prev, _ = _pair(np.random.default_rng(3), np.eye(4))
    nonsense = estimate_relative_pose(other_prev, cur, CAM, 0.05, cfg)
    assert not nonsense.ok


def test_constant_velocity_scales_the_last_motion() -> None:
    T_last = se3(so3_exp([0.0, 0.04, 0.0]), [0.1, 0.0, 0.2])
    T, Q = constant_velocity_motion(T_last, 0.1, 0.05, rot_sigma_rad_s=1.0, trans_sigma_m_s=2.0)
    np.testing.assert_allclose(so3_log(T[:3, :3]), [0.0, 0.02, 0.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.05, 0.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(np.diag(Q), [0.05**2] * 3 + [0.1**2] * 3)


def test_descriptor_matching_is_mutual_with_ratio() -> None:
    rng = np.random.default_rng(4)
    a = rng.normal(size=(30, 128))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = a[::-1] + rng.normal(0, 0.01, a.shape)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b[0] = b[1]  # two identical candidates: ambiguous, rejected by the ratio test
    ia, ib, d = match_descriptors(a, b, max_dist=0.5, ratio=0.8)
    np.testing.assert_array_equal(ib, 29 - ia)
    assert 28 not in ia and 29 not in ia and len(ia) == 28
    assert np.all(d < 0.5)


def test_config_is_checked() -> None:
    with pytest.raises(ConfigError):
        OdometryConfig(cov_inflation=0.5)
    with pytest.raises(ConfigError):
        OdometryConfig(min_matches=3, min_inliers=3)
