"""Stereo visual odometry between consecutive frames: the motion prior of the EKF prediction.

Landmarks of the previous frame are matched to the current frame by descriptor (mutual nearest neighbour and
ratio test), their stereo triangulations in the previous left camera are registered to the current left
pixels by P3P + LO-RANSAC (pycolmap), and the relative pose is refined by Gauss-Newton on the current stereo
pixels ``(u_left, v, u_right)``. Each residual is weighted by its full first-order covariance

    S_j = σ² I_3 + (∂z/∂X) Σ_X (∂z/∂X)^T,    Σ_X = (∂X/∂z_prev) σ² I_3 (∂X/∂z_prev)^T,

so the triangulation noise of the previous frame is marginalised out. The relative-pose covariance is the
inverse of the Gauss-Newton normal matrix at the optimum, multiplied by ``cov_inflation`` because the EKF
later uses the same current-frame pixels in its update (the two are not independent). By default the map stage
uses this covariance only for its association gates (``MapperConfig.odometry_gates_only``).

The relative pose is ``T_prev_cur`` (maps points of the current left camera into the previous one) and its
error is ``dR = dR̂ exp([δφ]x)``, ``dt = dt̂ + δt``; covariances are ordered ``(δφ rad, δt m)``, as
:func:`vision_submaps.mapping.observation.compose_pose` expects.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import ClassVar

import cv2
import numpy as np
import pycolmap
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import ConfigError
from vision_submaps.core.geometry import se3, so3_exp, so3_log
from vision_submaps.core.types import StereoKeypoints, StereoLandmarks

from .observation import observe, triangulate_stereo

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: χ²(3 dof) at 99 %, the inlier gate of stereo reprojection residuals.
CHI2_3_99 = 11.344866730144373

#: The Gauss-Newton refinement stops when its step (rad and m together) is shorter than this: a micro-radian
#: and a micrometre, three orders of magnitude below the frame-to-frame pose's own standard deviation. Its
#: steps shrink by a factor of about 50 each (the weights follow the pose), so a smaller bound only adds
#: iterations that change the pose by less.
GN_STEP_TOL = 1e-6


@dataclass(frozen=True)
class OdometryConfig:
    """Settings of the frame-to-frame stereo odometry."""

    max_descriptor_dist: float = 0.5  # largest L2 distance between unit RootSIFT descriptors for a match
    ratio_test: float = 0.85  # Lowe ratio: best / second-best descriptor distance must be below this
    min_disparity_px: float = 0.5  # previous-frame landmarks with smaller disparity are not triangulated
    pixel_sigma_px: float = 0.3  # std of each stereo pixel coordinate (u_left, v, u_right), pixels
    ransac_max_error_px: float = 3.0  # P3P RANSAC inlier threshold on left reprojection error, pixels
    ransac_confidence: float = 0.9999  # RANSAC confidence
    ransac_seed: int = 0  # RANSAC random seed (>= 0 makes runs deterministic)
    min_matches: int = 12  # fewer descriptor matches: odometry fails
    min_inliers: int = 10  # fewer inliers after refinement: odometry fails
    min_inlier_ratio: float = 0.3  # inliers / matches below this: odometry fails
    gn_iterations: int = 6  # Gauss-Newton iterations of the stereo refinement
    max_speed_m_s: float = 4.0  # implied translation speed above this is an implausible jump, m/s
    cov_inflation: float = 2.0  # covariance multiplier for the correlation with the EKF update (>= 1)
    # Corner keypoints (where the front end gives them, frontend.keypoints): also tried when the region
    # odometry fails or keeps fewer inliers than this; the estimate with more inliers gives the prediction.
    keypoint_below_inliers: int = 30
    keypoint_pixel_sigma_px: float = 0.7  # std of a keypoint's stereo pixel coordinates (FAST on a pyramid)
    keypoint_ratio: float = 0.8  # Lowe ratio of Hamming distances for keypoint matches between frames
    # When both fail: the turn from aligning the two frames' thumbnails (mapping.compass), then matches only
    # where it predicts each landmark and corner; with too few of those, the turn itself is the prediction.
    compass: bool = True
    compass_min_ncc: float = 0.9  # thumbnails aligned worse than this give no turn (true turns: 0.96-0.99)
    compass_window_rad: float = 0.05  # guided-match window radius, as an angle (20 px at f = 400)
    compass_sigma_rad: float = 0.02  # rotation std of a prediction by the turn alone (measured 0.1-0.9° off)

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {
            "min_disparity_px",
            "pixel_sigma_px",
            "ransac_confidence",
            "ransac_seed",
            "min_inlier_ratio",
            "gn_iterations",
            "max_speed_m_s",
            "cov_inflation",
            "keypoint_pixel_sigma_px",
            "keypoint_ratio",
            "compass_min_ncc",
            "compass_window_rad",
            "compass_sigma_rad",
        }
    )
    #: Settings that went, and why (a configuration that still names one fails with this reason).
    REMOVED_KEYS: ClassVar[dict[str, str]] = {
        "max_angular_speed_rad_s": "a turn is now implausible only when it exceeds the camera's horizontal field "
        "of view (no point could be seen in both frames); a turn of 56° in one frame was measured on a U-turn",
    }

    def __post_init__(self) -> None:
        if self.pixel_sigma_px <= 0 or self.ransac_max_error_px <= 0:
            raise ConfigError("OdometryConfig: pixel_sigma_px and ransac_max_error_px must be > 0")
        if self.cov_inflation < 1.0:
            raise ConfigError(f"OdometryConfig: cov_inflation={self.cov_inflation} must be >= 1")
        if self.min_inliers < 4 or self.min_matches < self.min_inliers:
            raise ConfigError("OdometryConfig: need min_matches >= min_inliers >= 4")
        if self.keypoint_below_inliers < 0 or self.keypoint_pixel_sigma_px <= 0:
            raise ConfigError(
                "OdometryConfig: need keypoint_below_inliers >= 0 and keypoint_pixel_sigma_px > 0"
            )
        if not 0.0 < self.keypoint_ratio <= 1.0:
            raise ConfigError(f"OdometryConfig: keypoint_ratio={self.keypoint_ratio} must be in (0, 1]")
        if (
            not -1.0 <= self.compass_min_ncc < 1.0
            or self.compass_window_rad <= 0
            or self.compass_sigma_rad <= 0
        ):
            raise ConfigError(
                "OdometryConfig: need compass_min_ncc in [-1, 1), compass_window_rad > 0 and compass_sigma_rad > 0"
            )


@dataclass(frozen=True)
class OdometryResult:
    """The relative motion between two consecutive frames.

    Attributes:
        ok: True when the estimate passed every check; otherwise ``T_prev_cur``/``cov`` are identity/zeros.
        T_prev_cur: (4, 4) current left camera in the previous left camera frame.
        cov: (6, 6) covariance of ``(δφ, δt)``, rad² / m².
        n_matches: descriptor matches between the frames.
        n_inliers: matches kept after RANSAC and the χ² check of the refinement.
        reason: why it failed ("" when ok).
        prev_index: (n_inliers,) int64 indices into the previous frame's landmarks.
        cur_index: (n_inliers,) int64 indices into the current frame's landmarks.
    """

    ok: bool
    T_prev_cur: Array
    cov: Array
    n_matches: int
    n_inliers: int
    reason: str = ""
    prev_index: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cur_index: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def inlier_ratio(self) -> float:
        """Inliers over matches (0 when there is no match)."""
        return self.n_inliers / self.n_matches if self.n_matches else 0.0


def stereo_measurements(landmarks: StereoLandmarks) -> Array:
    """(N, 3) ``(u_left, v, u_right)`` pixels of a frame's landmarks (``v`` from the left image)."""
    return np.column_stack(
        [landmarks.center_px[:, 0], landmarks.center_px[:, 1], landmarks.right_center_px[:, 0]]
    )


def usable_stereo(z: Array, min_disparity_px: float) -> NDArray[np.bool_]:
    """(N,) which stereo pixels ``(u_left, v, u_right)`` are finite with a disparity above ``min_disparity_px``
    (the points the odometry triangulates)."""
    return np.all(np.isfinite(z), axis=1) & (z[:, 0] - z[:, 2] > min_disparity_px)


def match_descriptors(
    desc_a: NDArray[np.floating], desc_b: NDArray[np.floating], max_dist: float, ratio: float
) -> tuple[NDArray[np.int64], NDArray[np.int64], Array]:
    """Mutual nearest neighbours between two sets of unit descriptors, with a ratio test.

    Returns:
        (k,) indices into ``a``, (k,) indices into ``b``, (k,) L2 distances.
    """
    if len(desc_a) == 0 or len(desc_b) == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy(), np.zeros(0)
    # float64 for the distance maths; descriptors are unit norm so |a-b|² = 2 - 2 a·b.
    sim = np.asarray(desc_a, dtype=np.float64) @ np.asarray(desc_b, dtype=np.float64).T
    dist = np.sqrt(np.clip(2.0 - 2.0 * sim, 0.0, None))
    best_b = np.argmin(dist, axis=1)
    best_a = np.argmin(dist, axis=0)
    ia = np.arange(len(desc_a))
    d1 = dist[ia, best_b]
    mutual = best_a[best_b] == ia
    if dist.shape[1] > 1:
        part = np.partition(dist, 1, axis=1)
        d2 = part[:, 1]
        ratio_ok = d1 < ratio * d2
    else:
        ratio_ok = np.ones(len(ia), dtype=bool)
    keep = mutual & ratio_ok & (d1 <= max_dist)
    return ia[keep].astype(np.int64), best_b[keep].astype(np.int64), d1[keep]


def constant_velocity_motion(
    T_prev_cur_last: Array, dt_last_s: float, dt_s: float, rot_sigma_rad_s: float, trans_sigma_m_s: float
) -> tuple[Array, Array]:
    """Constant-velocity prediction and its process noise.

    The last relative motion (over ``dt_last_s``) is scaled to ``dt_s`` on the rotation vector and the
    translation; the process noise is a white angular/linear velocity error::

        Q = diag(σ_ω² Δt² I_3, σ_v² Δt² I_3)

    Returns:
        T_prev_cur: (4, 4) predicted relative pose; Q: (6, 6) its covariance, ordered (δφ, δt).
    """
    scale = dt_s / dt_last_s if dt_last_s > 0 else 0.0
    phi = so3_log(T_prev_cur_last[:3, :3]) * scale
    t = T_prev_cur_last[:3, 3] * scale
    Q = np.diag([(rot_sigma_rad_s * dt_s) ** 2] * 3 + [(trans_sigma_m_s * dt_s) ** 2] * 3)
    return se3(so3_exp(phi), t), Q


def estimate_relative_pose(
    prev: StereoLandmarks, cur: StereoLandmarks, camera: StereoCamera, dt_s: float, config: OdometryConfig
) -> OdometryResult:
    """Relative pose ``T_prev_cur`` of two consecutive stereo frames and its covariance.

    Args:
        prev: landmarks of the previous frame.
        cur: landmarks of the current frame.
        camera: the rectified rig.
        dt_s: time between the frames, seconds (> 0), for the jump check.
        config: odometry settings.

    Returns:
        The estimate; ``ok`` is False (with a reason) on too few matches, a low inlier ratio, a failed
        RANSAC, a degenerate normal matrix or an implausible jump. Never raises for bad frames.
    """
    z_prev = stereo_measurements(prev)
    z_cur = stereo_measurements(cur)
    ip_all = np.flatnonzero(usable_stereo(z_prev, config.min_disparity_px))
    ic_all = np.flatnonzero(usable_stereo(z_cur, config.min_disparity_px))
    a, b, _ = match_descriptors(
        prev.descriptor[ip_all], cur.descriptor[ic_all], config.max_descriptor_dist, config.ratio_test
    )
    return register_matches(z_prev, z_cur, ip_all[a], ic_all[b], camera, dt_s, config)


def register_matches(
    z_prev: Array,
    z_cur: Array,
    ip: NDArray[np.int64],
    ic: NDArray[np.int64],
    camera: StereoCamera,
    dt_s: float,
    config: OdometryConfig,
    what: str = "matches",
) -> OdometryResult:
    """Registration of matched pairs (rows ``ip`` of ``z_prev`` with rows ``ic`` of ``z_cur``), which needs
    ``min_matches`` of them; ``prev_index``/``cur_index`` of the result index the inputs."""
    n = int(len(ip))
    if n < config.min_matches:
        return _fail(n, 0, f"too few {what} ({n} < {config.min_matches})")
    reg = _register_pairs(z_prev[ip], z_cur[ic], camera, dt_s, config)
    if not reg.ok:
        return replace(reg, n_matches=n)
    return replace(reg, n_matches=n, prev_index=ip[reg.cur_index], cur_index=ic[reg.cur_index])


def estimate_relative_pose_keypoints(
    prev: StereoKeypoints, cur: StereoKeypoints, camera: StereoCamera, dt_s: float, config: OdometryConfig
) -> OdometryResult:
    """Relative pose ``T_prev_cur`` from the corner keypoints of two consecutive frames
    (:mod:`vision_submaps.frontend.keypoints`): the same registration as :func:`estimate_relative_pose`, on
    ORB matches (mutual nearest Hamming neighbours with a ratio test) and at the keypoints' pixel noise
    ``keypoint_pixel_sigma_px``. ``prev_index``/``cur_index`` index the keypoints.
    """
    ip_all = np.flatnonzero(usable_stereo(prev.z_px, config.min_disparity_px))
    ic_all = np.flatnonzero(usable_stereo(cur.z_px, config.min_disparity_px))
    a, b = match_binary(prev.descriptor[ip_all], cur.descriptor[ic_all], config.keypoint_ratio)
    kcfg = replace(config, pixel_sigma_px=config.keypoint_pixel_sigma_px)
    return register_matches(prev.z_px, cur.z_px, ip_all[a], ic_all[b], camera, dt_s, kcfg, "keypoint matches")


def match_binary(
    desc_a: NDArray[np.uint8], desc_b: NDArray[np.uint8], ratio: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Mutual nearest neighbours between two sets of binary descriptors (Hamming), with a ratio test.

    Returns:
        (k,) indices into ``a`` and (k,) indices into ``b``.
    """
    e = np.zeros(0, dtype=np.int64)
    if len(desc_a) < 2 or len(desc_b) < 2:
        return e, e.copy()
    bf = cv2.BFMatcher(cv2.NORM_HAMMING)
    back = {m[0].queryIdx: m[0].trainIdx for m in bf.knnMatch(desc_b, desc_a, k=1) if m}
    ia, ib = [], []
    for m in bf.knnMatch(desc_a, desc_b, k=2):
        if len(m) == 2 and m[0].distance < ratio * m[1].distance and back.get(m[0].trainIdx) == m[0].queryIdx:
            ia.append(m[0].queryIdx)
            ib.append(m[0].trainIdx)
    return np.asarray(ia, dtype=np.int64), np.asarray(ib, dtype=np.int64)


def _register_pairs(
    z_prev: Array, z_cur: Array, camera: StereoCamera, dt_s: float, config: OdometryConfig
) -> OdometryResult:
    """Triangulate the previous frame's stereo pixels, register them to the current ones
    (:func:`register_to_points`) and reject implausible jumps; indices are rows of the inputs."""
    X_prev, J_tri = triangulate_stereo(camera, z_prev)
    cov_X = config.pixel_sigma_px**2 * J_tri @ J_tri.transpose(0, 2, 1)
    reg = register_to_points(X_prev, cov_X, z_cur, camera, config)
    if not reg.ok:
        return reg
    dR, dt = reg.T_prev_cur[:3, :3], reg.T_prev_cur[:3, 3]
    speed = float(np.linalg.norm(dt)) / dt_s
    turn = float(np.linalg.norm(so3_log(dR)))
    if speed > config.max_speed_m_s or turn > camera.horizontal_fov_rad:
        return _fail(
            reg.n_matches,
            reg.n_inliers,
            f"implausible jump ({speed:.2f} m/s, {math.degrees(turn):.0f}° turn)",
        )
    return reg


def register_to_points(
    points_ref_m: Array, points_cov_m2: Array, z_cur_px: Array, camera: StereoCamera, config: OdometryConfig
) -> OdometryResult:
    """Pose of the current stereo camera w.r.t. known 3D points: P3P LO-RANSAC, then stereo Gauss-Newton.

    Used for frame-to-frame odometry (points triangulated in the previous camera) and for relocalisation in a
    local map (points are map landmarks).

    Args:
        points_ref_m: (k, 3) points in the reference frame, metres (row ``j`` corresponds to ``z_cur_px[j]``).
        points_cov_m2: (k, 3, 3) their covariances, m² (marginalised into each residual's weight).
        z_cur_px: (k, 3) current ``(u_left, v, u_right)``, pixels.
        camera: the rectified rig.
        config: thresholds (RANSAC, inliers, pixel noise, covariance inflation).

    Returns:
        ``T_prev_cur`` is the current camera in the reference frame (``T_ref_cur``), ``cov`` its covariance
        ``(δφ, δt)``; ``cur_index`` holds the inlier rows of the inputs (``prev_index`` equals it).
    """
    n_matches = int(len(points_ref_m))
    if n_matches < config.min_matches:
        return _fail(n_matches, 0, f"too few matches ({n_matches} < {config.min_matches})")
    sigma2 = config.pixel_sigma_px**2
    pose = ransac_pnp(points_ref_m, z_cur_px[:, :2], camera, config)
    if pose is None:
        return _fail(n_matches, 0, "RANSAC found no pose")
    dR, dt, inliers = pose
    if inliers.sum() < config.min_inliers:
        return _fail(n_matches, int(inliers.sum()), "too few RANSAC inliers")

    info = np.zeros((6, 6))
    for _ in range(2):  # refine on the inliers, re-select inliers with the χ² gate, refine again
        dR, dt, info, chi2 = _refine(
            camera, dR, dt, points_ref_m, points_cov_m2, z_cur_px, inliers, sigma2, config.gn_iterations
        )
        if not (np.all(np.isfinite(info)) and np.all(np.isfinite(dR)) and np.all(np.isfinite(dt))):
            return _fail(n_matches, 0, "non-finite refinement")
        inliers = chi2 < CHI2_3_99
        if inliers.sum() < config.min_inliers:
            break
    n_in = int(inliers.sum())
    if n_in < config.min_inliers:
        return _fail(n_matches, n_in, f"too few inliers ({n_in} < {config.min_inliers})")
    if n_in / n_matches < config.min_inlier_ratio:
        return _fail(n_matches, n_in, f"low inlier ratio {n_in / n_matches:.2f}")
    try:
        cov = np.linalg.inv(info) * config.cov_inflation
    except np.linalg.LinAlgError:
        return _fail(n_matches, n_in, "singular normal matrix")
    cov = 0.5 * (cov + cov.T)
    if not np.all(np.isfinite(cov)) or np.linalg.eigvalsh(cov)[0] <= 0:
        return _fail(n_matches, n_in, "covariance not positive definite")
    rows = np.flatnonzero(inliers).astype(np.int64)
    return OdometryResult(
        ok=True,
        T_prev_cur=se3(dR, dt),
        cov=cov,
        n_matches=n_matches,
        n_inliers=n_in,
        prev_index=rows,
        cur_index=rows.copy(),
    )


def _fail(n_matches: int, n_inliers: int, reason: str) -> OdometryResult:
    """A failed odometry result (identity motion, zero covariance) with its reason."""
    logger.debug("visual odometry failed: %s", reason)
    return OdometryResult(
        ok=False,
        T_prev_cur=np.eye(4),
        cov=np.zeros((6, 6)),
        n_matches=n_matches,
        n_inliers=n_inliers,
        reason=reason,
    )


def ransac_pnp(
    X_prev: Array, uv_cur: Array, camera: StereoCamera, config: OdometryConfig
) -> tuple[Array, Array, NDArray[np.bool_]] | None:
    """P3P LO-RANSAC + refinement (pycolmap) of the camera w.r.t. reference points.

    Args:
        X_prev: (k, 3) points in the reference frame, metres.
        uv_cur: (k, 2) their left-image pixels in the current frame.
        camera: the rectified rig.
        config: RANSAC threshold, confidence and seed.

    Returns:
        ``(dR, dt, inlier mask)`` of ``T_ref_cur``, or None when no pose was found.
    """
    cam = pycolmap.Camera(
        model="PINHOLE",
        width=camera.width_px,
        height=camera.height_px,
        params=[camera.focal_px, camera.focal_px, camera.cx_px, camera.cy_px],
    )
    est = pycolmap.AbsolutePoseEstimationOptions()
    est.ransac.max_error = config.ransac_max_error_px
    est.ransac.confidence = config.ransac_confidence
    est.ransac.min_inlier_ratio = 0.05
    est.ransac.random_seed = config.ransac_seed
    ref = pycolmap.AbsolutePoseRefinementOptions()
    ref.loss_function_scale = config.ransac_max_error_px
    try:
        out = pycolmap.estimate_and_refine_absolute_pose(
            np.ascontiguousarray(uv_cur, dtype=np.float64),
            np.ascontiguousarray(X_prev, dtype=np.float64),
            cam,
            estimation_options=est,
            refinement_options=ref,
        )
    except (RuntimeError, ValueError) as exc:  # pycolmap raises on degenerate input
        logger.debug("pycolmap absolute pose raised: %s", exc)
        return None
    if out is None:
        return None
    T_cur_prev = np.asarray(out["cam_from_world"].matrix(), dtype=np.float64)  # (3, 4)
    R_cp, t_cp = T_cur_prev[:, :3], T_cur_prev[:, 3]
    if not (np.all(np.isfinite(R_cp)) and np.all(np.isfinite(t_cp))):
        return None
    dR = R_cp.T
    dt = -R_cp.T @ t_cp
    return dR, dt, np.asarray(out["inlier_mask"], dtype=bool)


def _refine(
    camera: StereoCamera,
    dR: Array,
    dt: Array,
    X_prev: Array,
    cov_X: Array,
    z_cur: Array,
    inliers: NDArray[np.bool_],
    sigma2: float,
    iterations: int,
) -> tuple[Array, Array, Array, Array]:
    """Gauss-Newton on the inliers' stereo residuals; returns dR, dt, normal matrix, χ² of all matches."""

    def normal(dR: Array, dt: Array) -> tuple[Array, Array, Array]:
        z_hat, H_pose, H_point, c = observe(camera, dR, dt, X_prev)
        S = sigma2 * np.eye(3) + H_point @ cov_X @ H_point.transpose(0, 2, 1)
        S_inv = np.linalg.inv(S)
        r = z_cur - z_hat
        chi2 = np.einsum("ni,nij,nj->n", r, S_inv, r)
        front = c[:, 2] > 1e-6
        chi2[~front] = np.inf
        use = inliers & front
        HtSi = H_pose[use].transpose(0, 2, 1) @ S_inv[use]  # (k, 6, 3)
        info = np.einsum("kij,kjl->il", HtSi, H_pose[use])
        g = np.einsum("kij,kj->i", HtSi, r[use])
        return info, g, chi2

    info, g, chi2 = normal(dR, dt)
    for _ in range(iterations):
        try:
            delta = np.linalg.solve(info, g)
        except np.linalg.LinAlgError:
            break
        dR = dR @ so3_exp(delta[:3])
        dt = dt + delta[3:]
        info, g, chi2 = normal(dR, dt)
        if np.linalg.norm(delta) < GN_STEP_TOL:
            break
    return dR, dt, info, chi2
