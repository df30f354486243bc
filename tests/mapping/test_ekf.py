"""Tests of the EKF maths: analytic Jacobians against central differences, covariance health, consistency."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from scipy.stats import chi2
from threadpoolctl import threadpool_limits

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import CalibrationError, VisionSubmapsError
from vision_submaps.core.geometry import so3_exp, so3_log
from vision_submaps.mapping.ekf import StereoEkf
from vision_submaps.mapping.observation import (
    anchored_point,
    change_frame_jacobians,
    compose_pose,
    inverse_observe,
    observe,
    project_stereo,
    stereo_to_anchored,
    triangulate_stereo,
)


@pytest.fixture(autouse=True)
def _single_blas_thread() -> Iterator[None]:
    """Small dense algebra is faster and deterministic with one BLAS thread."""
    with threadpool_limits(1):
        yield


CAM = StereoCamera(
    fx_px=450.0, fy_px=450.0, cx_px=320.5, cy_px=240.5, baseline_m=0.12, width_px=640, height_px=480
)
EPS = 1e-6


def _random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return so3_exp(rng.normal(0, 0.5, 3)), rng.normal(0, 1.0, 3)


def _perturb(R: np.ndarray, p: np.ndarray, dx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The error-state retraction of the module: R exp([δθ]x), p + δp."""
    return R @ so3_exp(dx[:3]), p + dx[3:]


def _points_in_front(rng: np.random.Generator, R: np.ndarray, p: np.ndarray, n: int) -> np.ndarray:
    c = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(1.5, 8, n)])
    return c @ R.T + p


# -- Jacobians ---------------------------------------------------------------------------------------------


def test_observation_jacobians_match_central_differences() -> None:
    rng = np.random.default_rng(0)
    R, p = _random_pose(rng)
    m = _points_in_front(rng, R, p, 20)
    z, H_pose, H_point, _ = observe(CAM, R, p, m)
    for k in range(6):
        d = np.zeros(6)
        d[k] = EPS
        Rp, pp = _perturb(R, p, d)
        Rm, pm = _perturb(R, p, -d)
        num = (observe(CAM, Rp, pp, m)[0] - observe(CAM, Rm, pm, m)[0]) / (2 * EPS)
        np.testing.assert_allclose(H_pose[:, :, k], num, rtol=1e-5, atol=1e-4)
    for k in range(3):
        d = np.zeros(3)
        d[k] = EPS
        num = (observe(CAM, R, p, m + d)[0] - observe(CAM, R, p, m - d)[0]) / (2 * EPS)
        np.testing.assert_allclose(H_point[:, :, k], num, rtol=1e-5, atol=1e-4)
    # Stereo geometry: v shared, disparity f b / z.
    c = (m - p) @ R
    np.testing.assert_allclose(z[:, 0] - z[:, 2], CAM.focal_px * CAM.baseline_m / c[:, 2], rtol=1e-12)


def test_inverse_observation_is_inverse_and_jacobians_match() -> None:
    rng = np.random.default_rng(1)
    R, p = _random_pose(rng)
    m = _points_in_front(rng, R, p, 15)
    z = observe(CAM, R, p, m)[0]
    m_back, J_pose, J_z = inverse_observe(CAM, R, p, z)
    np.testing.assert_allclose(m_back, m, atol=1e-9)
    for k in range(6):
        d = np.zeros(6)
        d[k] = EPS
        Rp, pp = _perturb(R, p, d)
        Rm, pm = _perturb(R, p, -d)
        num = (inverse_observe(CAM, Rp, pp, z)[0] - inverse_observe(CAM, Rm, pm, z)[0]) / (2 * EPS)
        np.testing.assert_allclose(J_pose[:, :, k], num, rtol=1e-5, atol=1e-6)
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-4
        num = (inverse_observe(CAM, R, p, z + d)[0] - inverse_observe(CAM, R, p, z - d)[0]) / 2e-4
        np.testing.assert_allclose(J_z[:, :, k], num, rtol=1e-5, atol=1e-8)
    c, Jc = triangulate_stereo(CAM, z)
    zz, Jp = project_stereo(CAM, c)
    np.testing.assert_allclose(zz, z, atol=1e-9)
    np.testing.assert_allclose(Jp @ Jc, np.broadcast_to(np.eye(3), Jc.shape), atol=1e-9)


def test_pose_composition_jacobians_match_central_differences() -> None:
    rng = np.random.default_rng(2)
    R, p = _random_pose(rng)
    dR, dt = _random_pose(rng)
    R_new, p_new, F, G = compose_pose(R, p, dR, dt)

    def err(Ra: np.ndarray, pa: np.ndarray) -> np.ndarray:
        return np.concatenate([so3_log(R_new.T @ Ra), pa - p_new])

    for k in range(6):
        d = np.zeros(6)
        d[k] = EPS
        plus = err(*compose_pose(*_perturb(R, p, d), dR, dt)[:2])
        minus = err(*compose_pose(*_perturb(R, p, -d), dR, dt)[:2])
        np.testing.assert_allclose(F[:, k], (plus - minus) / (2 * EPS), atol=1e-6)
        plus = err(*compose_pose(R, p, *_perturb(dR, dt, d))[:2])
        minus = err(*compose_pose(R, p, *_perturb(dR, dt, -d))[:2])
        np.testing.assert_allclose(G[:, k], (plus - minus) / (2 * EPS), atol=1e-6)


def test_change_of_frame_jacobians_match_central_differences() -> None:
    rng = np.random.default_rng(3)
    R, p = _random_pose(rng)
    m = rng.normal(0, 3, (5, 3))

    def f(Ra: np.ndarray, pa: np.ndarray, ma: np.ndarray) -> np.ndarray:
        return (ma - pa) @ Ra

    J_theta, J_p, J_m = change_frame_jacobians(R, f(R, p, m))
    for k in range(3):
        d = np.zeros(6)
        d[k] = EPS
        num = (f(*_perturb(R, p, d), m) - f(*_perturb(R, p, -d), m)) / (2 * EPS)
        np.testing.assert_allclose(J_theta[:, :, k], num, atol=1e-6)
        e = np.zeros(3)
        e[k] = EPS
        np.testing.assert_allclose(J_p[:, k], (f(R, p + e, m) - f(R, p - e, m))[0] / (2 * EPS), atol=1e-6)
        np.testing.assert_allclose(J_m[:, k], (f(R, p, m + e) - f(R, p, m - e))[0] / (2 * EPS), atol=1e-6)


def test_anchored_inverse_depth_parameters_and_jacobians() -> None:
    rng = np.random.default_rng(11)
    R, p = _random_pose(rng)
    m = _points_in_front(rng, R, p, 12)
    z = observe(CAM, R, p, m)[0]
    y, A = stereo_to_anchored(CAM, z)
    k = len(m)
    R_a, p_a = np.broadcast_to(R, (k, 3, 3)), np.broadcast_to(p, (k, 3))
    m_back, J = anchored_point(y, R_a, p_a)
    np.testing.assert_allclose(m_back, m, atol=1e-9)  # the anchor is the observing camera
    for j in range(3):
        d = np.zeros(3)
        d[j] = 1e-7
        num = (anchored_point(y + d, R_a, p_a)[0] - anchored_point(y - d, R_a, p_a)[0]) / 2e-7
        np.testing.assert_allclose(J[:, :, j], num, rtol=1e-6, atol=1e-6)
        e = np.zeros(3)
        e[j] = 1e-3
        num = (stereo_to_anchored(CAM, z + e)[0] - stereo_to_anchored(CAM, z - e)[0]) / 2e-3
        np.testing.assert_allclose(np.broadcast_to(A[:, j], (k, 3)), num, rtol=1e-9, atol=1e-12)


def _mixed_filter(rng: np.random.Generator) -> tuple[StereoEkf, np.ndarray, np.ndarray]:
    """A filter with 5 inverse-depth and 4 Cartesian landmarks seen from a random pose, then moved."""
    R, p = _random_pose(rng)
    ekf = StereoEkf(R, p, pose_cov=np.diag([1e-4] * 3 + [1e-3] * 3))
    m = _points_in_front(rng, R, p, 9)
    z = observe(CAM, R, p, m)[0]
    ekf.augment(CAM, z[:5], np.eye(3))
    ekf.augment(CAM, z[5:], np.eye(3), inverse_depth=False)
    ekf.predict(so3_exp([0.01, -0.02, 0.015]), np.array([0.05, -0.02, 0.1]), np.diag([1e-5] * 3 + [1e-4] * 3))
    return ekf, m, z


def test_filter_observation_jacobians_match_central_differences() -> None:
    """``StereoEkf.observe`` differentiates w.r.t. each landmark's own parameters (inverse depth or point)."""
    ekf, _, _ = _mixed_filter(np.random.default_rng(12))
    slots = np.arange(ekf.n_landmarks)
    assert ekf.inverse_depth.tolist() == [True] * 5 + [False] * 4
    _, H_pose, H_point, _ = ekf.observe(CAM, slots)
    R, p, y = ekf.R.copy(), ekf.p.copy(), ekf.params.copy()
    for k in range(6):
        d = np.zeros(6)
        d[k] = EPS
        ekf.R, ekf.p = _perturb(R, p, d)
        plus = ekf.observe(CAM, slots)[0]
        ekf.R, ekf.p = _perturb(R, p, -d)
        minus = ekf.observe(CAM, slots)[0]
        np.testing.assert_allclose(H_pose[:, :, k], (plus - minus) / (2 * EPS), rtol=1e-5, atol=1e-4)
    ekf.R, ekf.p = R, p
    for k in range(3):
        step = np.where(ekf.inverse_depth, 1e-7, EPS)  # parameters of very different scales
        d = np.zeros_like(y)
        d[:, k] = step
        ekf.params = y + d
        plus = ekf.observe(CAM, slots)[0]
        ekf.params = y - d
        minus = ekf.observe(CAM, slots)[0]
        num = (plus - minus) / (2 * step[:, None])
        np.testing.assert_allclose(H_point[:, :, k], num, rtol=1e-5, atol=1e-3)
    ekf.params = y


def test_inverse_depth_initial_covariance_is_exact_in_the_pixels() -> None:
    """The pixel term of a new inverse-depth landmark does not depend on its disparity; the pose term is
    ``J_x P_xx J_x^T`` with ``J_x`` the derivative of its parameters w.r.t. the creating camera's pose error."""
    sigma2 = 0.25
    exact = StereoEkf()
    z = np.array([[350.0, 200.0, 342.0], [350.0, 200.0, 320.0]])  # same pixel, disparity 8 and 30 px
    exact.augment(CAM, z, sigma2 * np.eye(3))
    cov = exact.param_cov(np.arange(2))
    np.testing.assert_allclose(cov[0], cov[1], rtol=1e-12)
    A = stereo_to_anchored(CAM, z)[1]
    np.testing.assert_allclose(cov[0], sigma2 * A @ A.T, rtol=1e-12)
    cart = StereoEkf()
    cart.augment(CAM, z, sigma2 * np.eye(3), inverse_depth=False)
    depth_var = cart.landmark_cov(np.arange(2))[:, 2, 2]
    assert depth_var[0] / depth_var[1] == pytest.approx((30.0 / 8.0) ** 4, rel=1e-9)
    # Pose term: with P_xx = I the cross-covariance is J_x itself; compare with central differences of the
    # true point's parameters in the fixed anchor frame when the true camera is the estimate perturbed.
    rng = np.random.default_rng(13)
    R, p = _random_pose(rng)
    ekf = StereoEkf(R, p, pose_cov=np.eye(6))
    ekf.augment(CAM, z, sigma2 * np.eye(3))
    c = triangulate_stereo(CAM, z)[0]

    def params_in_anchor(dx: np.ndarray) -> np.ndarray:
        Rt, pt = _perturb(R, p, dx)
        c_a = (c @ Rt.T + pt - p) @ R
        return np.column_stack([c_a[:, 0] / c_a[:, 2], c_a[:, 1] / c_a[:, 2], 1.0 / c_a[:, 2]])

    for k in range(6):
        d = np.zeros(6)
        d[k] = EPS
        num = (params_in_anchor(d) - params_in_anchor(-d)) / (2 * EPS)
        np.testing.assert_allclose(ekf.P[6:, k].reshape(2, 3), num, rtol=1e-5, atol=1e-9)


def test_cartesian_covariance_gives_the_same_innovations() -> None:
    """A filter rebuilt from ``landmarks`` and ``cartesian_cov`` (all Cartesian) predicts the same ``z`` and ``S``."""
    ekf, _, _ = _mixed_filter(np.random.default_rng(14))
    P_cart = ekf.cartesian_cov()
    slots = np.arange(ekf.n_landmarks)
    np.testing.assert_allclose(
        np.stack([P_cart[6 + 3 * i : 9 + 3 * i, 6 + 3 * i : 9 + 3 * i] for i in slots]),
        ekf.landmark_cov(slots),
        rtol=1e-12,
    )
    _assert_spd(P_cart)
    cart = StereoEkf.from_state(ekf.R, ekf.p, ekf.landmarks, P_cart)
    assert not np.any(cart.inverse_depth)
    z0, Hp0, Hm0, _ = ekf.observe(CAM, slots)
    z1, Hp1, Hm1, _ = cart.observe(CAM, slots)
    np.testing.assert_allclose(z1, z0, atol=1e-9)
    S0 = ekf.joint_terms(slots, Hp0, Hm0, np.eye(3))[1]
    S1 = cart.joint_terms(slots, Hp1, Hm1, np.eye(3))[1]
    np.testing.assert_allclose(S1, S0, rtol=1e-8, atol=1e-10)


def test_switch_to_cartesian_keeps_the_innovations_and_the_linearity_index() -> None:
    ekf, m, z = _mixed_filter(np.random.default_rng(15))
    slots = np.arange(ekf.n_landmarks)
    z0, Hp0, Hm0, _ = ekf.observe(CAM, slots)
    S0 = ekf.joint_terms(slots, Hp0, Hm0, np.eye(3))[1]
    lin = ekf.linearity_index(slots)
    assert np.all(lin[5:] == 0.0) and np.all(lin[:5] > 0.0)  # Cartesian landmarks: 0
    points_before = ekf.landmarks
    ekf.to_cartesian(np.array([1, 3, 6]))  # slot 6 is Cartesian already
    assert ekf.inverse_depth.tolist() == [True, False, True, False, True] + [False] * 4
    np.testing.assert_allclose(ekf.landmarks, points_before, atol=1e-12)
    z1, Hp1, Hm1, _ = ekf.observe(CAM, slots)
    S1 = ekf.joint_terms(slots, Hp1, Hm1, np.eye(3))[1]
    np.testing.assert_allclose(z1, z0, atol=1e-9)
    np.testing.assert_allclose(S1, S0, rtol=1e-8, atol=1e-10)
    _assert_spd(ekf.P)


def test_linearity_index_on_hand_worked_geometry() -> None:
    """``L = 4 σ_Z |cos a| / d`` with ``σ_Z = σ_ρ / ρ²`` (depth std along the anchor's optical axis), by hand.

    Exact pose (no pose term): ``ρ = d_px / (f b)`` has ``σ_ρ = √2 σ / (f b)``. Seen from the anchor
    (``a = 0``) a point on the optical axis is at ``d = 1/ρ``, so ``L = 4 σ_ρ / ρ = 4 √2 σ / d_px``. An
    off-axis point of the same disparity is ``‖(α, β, 1)‖`` times farther, with the same ``σ_Z``: ``L`` is
    ``‖(α, β, 1)‖`` times smaller (the index of Civera et al., with the std along the ray, would be the
    on-axis value).
    """
    sigma, d_px = 0.5, 20.0
    f, b = CAM.focal_px, CAM.baseline_m
    du, dv = 200.0, 150.0
    z = np.array(
        [
            [CAM.cx_px, CAM.cy_px, CAM.cx_px - d_px],  # on the optical axis
            [CAM.cx_px + du, CAM.cy_px + dv, CAM.cx_px + du - d_px],  # off axis, same disparity
            [CAM.cx_px - 50.0, CAM.cy_px, CAM.cx_px - 50.0 - d_px],  # pushed beyond infinity below
        ]
    )
    ekf = StereoEkf()
    ekf.augment(CAM, z, sigma**2 * np.eye(3))
    ekf.augment(CAM, z[:1], sigma**2 * np.eye(3), inverse_depth=False)
    ekf.params[2, 2] = -0.01
    rho = d_px / (f * b)
    sigma_rho = np.sqrt(2.0) * sigma / (f * b)
    assert ekf.param_cov(np.array([0]))[0, 2, 2] == pytest.approx(sigma_rho**2, rel=1e-12)
    lin = ekf.linearity_index(np.arange(4))
    assert lin[0] == pytest.approx(4 * sigma_rho / rho, rel=1e-12)
    assert lin[0] == pytest.approx(4 * np.sqrt(2.0) * sigma / d_px, rel=1e-12)
    ray_norm = np.sqrt(1.0 + (du / f) ** 2 + (dv / f) ** 2)
    assert lin[1] == pytest.approx(4 * sigma_rho / (rho * ray_norm), rel=1e-12)
    assert lin[2] == np.inf and lin[3] == 0.0  # beyond infinity; Cartesian
    # The camera moved sideways by X (still exact): the on-axis point at depth Z = 1/ρ is seen at distance
    # √(X² + Z²) under cos a = Z / √(X² + Z²), so L = 4 σ_ρ Z² · Z / (X² + Z²).
    X, Z = 1.0, 1.0 / rho
    ekf.predict(np.eye(3), np.array([X, 0.0, 0.0]), np.zeros((6, 6)))
    lin = ekf.linearity_index(np.arange(4))
    assert lin[0] == pytest.approx(4 * sigma_rho * Z**3 / (X**2 + Z**2), rel=1e-12)


# -- the filter ----------------------------------------------------------------------------------------------


def _assert_spd(P: np.ndarray) -> None:
    assert np.all(np.isfinite(P))
    np.testing.assert_allclose(P, P.T, atol=1e-12 * max(1.0, np.abs(P).max()))
    if not np.any(P[:6]):
        P = P[6:, 6:]  # the anchor frame of a local map: the pose is exact, the landmarks must be PD
    if P.size:
        np.linalg.cholesky(P)  # raises LinAlgError unless positive definite


def test_joint_terms_equal_dense_formulas() -> None:
    rng = np.random.default_rng(4)
    ekf = StereoEkf(pose_cov=np.diag([1e-4] * 3 + [1e-3] * 3))
    pts = _points_in_front(rng, np.eye(3), np.zeros(3), 12)
    ekf.augment(CAM, observe(CAM, np.eye(3), np.zeros(3), pts)[0], np.eye(3))
    slots = np.array([1, 4, 7, 10])
    _, Hp, Hm, _ = ekf.observe(CAM, slots)
    R_meas = 0.7 * np.eye(3)
    PHt, S = ekf.joint_terms(slots, Hp, Hm, R_meas)
    H = np.zeros((12, ekf.P.shape[0]))
    for k, s in enumerate(slots):
        H[3 * k : 3 * k + 3, :6] = Hp[k]
        H[3 * k : 3 * k + 3, 6 + 3 * s : 9 + 3 * s] = Hm[k]
    np.testing.assert_allclose(PHt, ekf.P @ H.T, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(S, H @ ekf.P @ H.T + np.kron(np.eye(4), R_meas), rtol=1e-10, atol=1e-10)
    blocks = ekf.innovation_cov_blocks(slots, Hp, Hm, R_meas)
    for k in range(4):
        np.testing.assert_allclose(blocks[k], S[3 * k : 3 * k + 3, 3 * k : 3 * k + 3], rtol=1e-10, atol=1e-10)


def _simulate_filter_run(
    seed: int, n_frames: int, check_every_step: bool, inverse_depth: bool = True
) -> list[float]:
    """Drive the filter with ground-truth association; return the pose NEES of every frame.

    Points are scattered around a circular trajectory; odometry is the true relative pose plus noise drawn
    from its stated covariance; observations have Gaussian pixel noise of the stated covariance. New landmarks
    are anchored inverse-depth points, or Cartesian ones when ``inverse_depth`` is False
    (``benchmarks/bench_ekf.py --filter-nees``).
    """
    rng = np.random.default_rng(seed)
    sigma_px = 0.8
    meas_cov = sigma_px**2 * np.eye(3)
    world = np.column_stack([rng.uniform(-8, 8, 600), rng.uniform(-1.5, 1.5, 600), rng.uniform(-8, 8, 600)])
    yaw_rate = 2 * np.pi / 200

    # Camera pose in the world (= map frame at frame 0): circle of radius 3 m in the x-z plane.
    def gt_pose(k: int) -> tuple[np.ndarray, np.ndarray]:
        a = yaw_rate * k
        return so3_exp([0.0, a, 0.0]), np.array([3 * np.sin(a), 0.0, 3 * (1 - np.cos(a)) - 3.0])

    R0, p0 = gt_pose(0)
    world_map = (world - p0) @ R0  # map frame = first camera
    ekf = StereoEkf()
    ids: list[int] = []
    nees: list[float] = []
    rel_cov = np.diag([2e-6] * 3 + [4e-6] * 3)
    for k in range(n_frames):
        Rk, pk = gt_pose(k)
        Rm, pm = R0.T @ Rk, R0.T @ (pk - p0)
        if k > 0:
            Rq, pq = gt_pose(k - 1)
            dR, dt = Rq.T @ Rk, Rq.T @ (pk - pq)
            noise = rng.multivariate_normal(np.zeros(6), rel_cov)
            ekf.predict(dR @ so3_exp(noise[:3]), dt + noise[3:], rel_cov)
            if check_every_step:
                _assert_spd(ekf.P)
        z_true, _, _, c = observe(CAM, Rm, pm, world_map)
        visible = (
            (c[:, 2] > 0.5)
            & (c[:, 2] < 5)
            & (np.abs(z_true[:, 0] - 320) < 310)
            & (np.abs(z_true[:, 1] - 240) < 230)
        )
        z = z_true + rng.normal(0, sigma_px, z_true.shape)
        in_map = np.zeros(len(world), dtype=bool)
        in_map[ids] = True
        obs_known = np.flatnonzero(visible & in_map)[:60]
        if len(obs_known):
            slots = np.array([ids.index(i) for i in obs_known])
            z_hat, Hp, Hm, _ = ekf.observe(CAM, slots)
            PHt, S = ekf.joint_terms(slots, Hp, Hm, meas_cov)
            ekf.update(slots, z[obs_known] - z_hat, PHt, S)
            if check_every_step:
                _assert_spd(ekf.P)
        new = np.flatnonzero(visible & ~in_map)[:15]
        if len(new) and ekf.n_landmarks < 120:
            ekf.augment(CAM, z[new], meas_cov, inverse_depth=inverse_depth)
            ids.extend(int(i) for i in new)
            if check_every_step:
                _assert_spd(ekf.P)
        # Remove landmarks that fell out of view, to exercise removal.
        _, _, _, c_all = ekf.observe(CAM, np.arange(ekf.n_landmarks))
        gone = np.flatnonzero(c_all[:, 2] < 0.5)
        if len(gone):
            ekf.remove(gone)
            ids = [i for j, i in enumerate(ids) if j not in set(gone.tolist())]
            if check_every_step:
                _assert_spd(ekf.P)
        if k > 0:
            e = np.concatenate([so3_log(ekf.R.T @ Rm), pm - ekf.p])
            nees.append(float(e @ np.linalg.solve(ekf.pose_cov, e)))
    return nees


def test_covariance_stays_spd_on_long_run() -> None:
    nees = _simulate_filter_run(seed=10, n_frames=300, check_every_step=True)
    assert len(nees) == 299
    assert np.all(np.isfinite(nees))


def test_pose_nees_within_95_percent_bounds() -> None:
    runs = 12
    per_run = [
        np.mean(_simulate_filter_run(seed=100 + r, n_frames=60, check_every_step=False)) for r in range(runs)
    ]
    anees = float(np.mean(per_run))
    lo, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    assert lo <= anees <= hi, f"average NEES {anees:.2f} outside [{lo:.2f}, {hi:.2f}]"


@pytest.mark.parametrize("inverse_depth", [True, False])
def test_reanchor_expresses_landmarks_in_camera_frame(inverse_depth: bool) -> None:
    rng = np.random.default_rng(5)
    R, p = _random_pose(rng)
    ekf = StereoEkf(R, p, pose_cov=np.diag([1e-4] * 3 + [1e-3] * 3))
    m = _points_in_front(rng, R, p, 6)
    ekf.augment(CAM, observe(CAM, R, p, m)[0], np.eye(3), inverse_depth=inverse_depth)
    new = ekf.reanchor(np.array([0, 2, 5]))
    np.testing.assert_allclose(new.landmarks, (m[[0, 2, 5]] - p) @ R, atol=1e-9)
    np.testing.assert_allclose(new.pose_cov, np.zeros((6, 6)))
    assert np.all(new.inverse_depth == inverse_depth)
    # The carried landmarks' covariance equals the pixel-only covariance of a fresh triangulation from the
    # same camera (the camera pose uncertainty cancels in the camera frame), in the same parametrisation.
    fresh = StereoEkf()
    fresh.augment(CAM, observe(CAM, R, p, m[[0, 2, 5]])[0], np.eye(3), inverse_depth=inverse_depth)
    np.testing.assert_allclose(new.params, fresh.params, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(new.P[6:, 6:], fresh.P[6:, 6:], rtol=1e-7, atol=1e-12)


def test_bad_inputs_raise_project_errors() -> None:
    with pytest.raises(CalibrationError):
        StereoCamera(fx_px=0.0, fy_px=0.0, cx_px=1.0, cy_px=1.0, baseline_m=0.1, width_px=10, height_px=10)
    ekf = StereoEkf()
    with pytest.raises(VisionSubmapsError):
        ekf.predict(np.eye(3), np.zeros(3), np.full((6, 6), np.nan))
    with pytest.raises(VisionSubmapsError):
        ekf.augment(CAM, np.array([[300.0, 200.0, 300.0]]), np.eye(3))  # zero disparity
    assert ekf.is_finite() and ekf.n_landmarks == 0
    # An update that pushes an inverse-depth landmark beyond infinity leaves it finite but never in front.
    ekf.augment(CAM, np.array([[300.0, 200.0, 290.0], [320.0, 240.0, 300.0]]), np.eye(3))
    ekf.params[0, 2] = -0.01
    assert ekf.beyond_infinity().tolist() == [True, False]
    z, Hp, Hm, c = ekf.observe(CAM, np.arange(2))
    assert c[0, 2] < 0 < c[1, 2]
    assert np.all(np.isfinite(z)) and np.all(np.isfinite(Hp)) and np.all(np.isfinite(Hm))


def test_inflate_landmarks_touches_only_the_landmark_blocks() -> None:
    rng = np.random.default_rng(3)
    ekf = StereoEkf(pose_cov=np.diag([1e-5] * 3 + [1e-4] * 3))
    pts = np.column_stack([rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4), rng.uniform(2, 5, 4)])
    ekf.augment(CAM, observe(CAM, np.eye(3), np.zeros(3), pts)[0], 0.25 * np.eye(3))
    before = ekf.P.copy()
    A = rng.normal(size=(2, 3, 3))
    extra = A @ A.transpose(0, 2, 1)
    ekf.inflate_landmarks(np.array([1, 3]), extra)
    expected = before.copy()
    for slot, block in zip((1, 3), extra, strict=True):
        i = 6 + 3 * slot
        expected[i : i + 3, i : i + 3] += block
    np.testing.assert_allclose(ekf.P, expected, rtol=0, atol=1e-15)
    _assert_spd(ekf.P)


def test_joint_compatibility_drops_exactly_the_inconsistent_pairs() -> None:
    """Consistent observations all pass the joint χ² test; two shifted by 12 px among 40 are the pairs dropped,
    the worst first; the kept pairs' S is the filter's for them."""
    from vision_submaps.mapping.association import Prediction, joint_compatibility

    rng = np.random.default_rng(7)
    ekf = StereoEkf(pose_cov=np.diag([1e-6] * 3 + [1e-5] * 3))
    pts = _points_in_front(rng, np.eye(3), np.zeros(3), 40)
    z_true = observe(CAM, np.eye(3), np.zeros(3), pts)[0]
    meas_cov = 0.25 * np.eye(3)
    ekf.augment(CAM, z_true, meas_cov)
    slots = np.arange(40)
    z_hat, Hp, Hm, _ = ekf.observe(CAM, slots)
    pred = Prediction(slots, z_hat, Hp, Hm)
    z = z_hat + rng.normal(0.0, 0.5, z_hat.shape)
    rows = cols = np.arange(40)
    kept_r, kept_c, PHt, S = joint_compatibility(ekf, pred, rows, cols, z, meas_cov, 0.99)
    assert kept_r.tolist() == rows.tolist() and S.shape == (120, 120)
    z_bad = z.copy()
    z_bad[[5, 23], 0] += [12.0, 20.0]
    z_bad[[5, 23], 2] += [12.0, 20.0]  # both images: a consistent-looking but wrong pixel
    kept_r, kept_c, PHt, S = joint_compatibility(ekf, pred, rows, cols, z_bad, meas_cov, 0.99)
    assert sorted(set(rows.tolist()) - set(kept_r.tolist())) == [5, 23]
    assert kept_c.tolist() == kept_r.tolist()
    _, S_all = ekf.joint_terms(slots[kept_r], Hp[kept_r], Hm[kept_r], meas_cov)
    np.testing.assert_allclose(S, S_all, rtol=1e-12, atol=1e-12)
    assert PHt.shape == (ekf.P.shape[0], 3 * len(kept_r))
