"""The EKF's rectified-stereo observation model, its inverses and their Jacobians; pose composition.

Plain numpy functions without state: :class:`vision_submaps.mapping.ekf.StereoEkf` is built on them, the
odometry (:mod:`vision_submaps.mapping.odometry`) and the mapper use them too. Errors follow the filter's
conventions (:mod:`vision_submaps.mapping.ekf`): a right (camera-frame) rotation error
``R = R̂ exp([δθ]x)``, ``p = p̂ + δp``, pose blocks ordered ``(δθ [rad], δp [m])``.

Observation model (rectified stereo, shared focal length ``f``, principal point ``(cx, cy)``, baseline ``b``)::

    c = R^T (m - p)                                  point in the left camera frame
    z = h(c) = [f c_x / c_z + cx,  f c_y / c_z + cy,  f (c_x - b) / c_z + cx]     (u_left, v, u_right) px

Its Jacobians, with ``c`` the predicted camera point::

    ∂c/∂δθ = [c]x,   ∂c/∂δp = -R^T,   ∂c/∂m = R^T,   ∂c/∂y = R^T ∂m/∂y

with ``∂m/∂y = R_a ∂c_a/∂y``, ``c_a = (α, β, 1)/ρ`` for an anchored landmark (:func:`anchored_point`) and
``I`` for a Cartesian one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.geometry import skew

Array = NDArray[np.float64]


def project_stereo(camera: StereoCamera, points_cam: Array) -> tuple[Array, Array]:
    """Stereo pixels of points in the left camera frame, and the Jacobian w.r.t. the point.

    Args:
        camera: the rectified rig.
        points_cam: (N, 3) points in the left camera frame, metres (``z > 0`` for a meaningful result).

    Returns:
        z: (N, 3) ``(u_left, v, u_right)`` pixels.
        J: (N, 3, 3) ``∂z/∂c``.
    """
    c = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    f, b = camera.focal_px, camera.baseline_m
    inv_z = 1.0 / c[:, 2]
    x, y = c[:, 0], c[:, 1]
    z = np.empty_like(c)
    z[:, 0] = f * x * inv_z + camera.cx_px
    z[:, 1] = f * y * inv_z + camera.cy_px
    z[:, 2] = f * (x - b) * inv_z + camera.cx_px
    J = np.zeros((c.shape[0], 3, 3))
    fz = f * inv_z
    J[:, 0, 0] = fz
    J[:, 0, 2] = -fz * x * inv_z
    J[:, 1, 1] = fz
    J[:, 1, 2] = -fz * y * inv_z
    J[:, 2, 0] = fz
    J[:, 2, 2] = -fz * (x - b) * inv_z
    return z, J


def observe(
    camera: StereoCamera, R_map_cam: Array, p_map_cam: Array, points_map: Array
) -> tuple[Array, Array, Array, Array]:
    """Predicted stereo measurements of map points and their Jacobians w.r.t. the error state.

    Args:
        camera: the rectified rig.
        R_map_cam: (3, 3) camera orientation in the map.
        p_map_cam: (3,) camera centre in the map, metres.
        points_map: (N, 3) landmark positions in the map frame, metres.

    Returns:
        z: (N, 3) predicted ``(u_left, v, u_right)``, pixels.
        H_pose: (N, 3, 6) ``∂z/∂(δθ, δp)``.
        H_point: (N, 3, 3) ``∂z/∂m``.
        points_cam: (N, 3) the points in the left camera frame, metres.
    """
    R = np.asarray(R_map_cam, dtype=np.float64)
    m = np.asarray(points_map, dtype=np.float64).reshape(-1, 3)
    c = (m - np.asarray(p_map_cam, dtype=np.float64).reshape(1, 3)) @ R  # rows are R^T (m - p)
    z, Jc = project_stereo(camera, c)
    # ∂c/∂δθ = [c]x for every point, built without a Python loop.
    Cx = np.zeros((c.shape[0], 3, 3))
    Cx[:, 0, 1], Cx[:, 0, 2] = -c[:, 2], c[:, 1]
    Cx[:, 1, 0], Cx[:, 1, 2] = c[:, 2], -c[:, 0]
    Cx[:, 2, 0], Cx[:, 2, 1] = -c[:, 1], c[:, 0]
    H_point = Jc @ R.T  # (N,3,3) @ R^T
    H_pose = np.concatenate([Jc @ Cx, -H_point], axis=2)
    return z, H_pose, H_point, c


def triangulate_stereo(camera: StereoCamera, z: Array) -> tuple[Array, Array]:
    """Points in the left camera frame from stereo pixels, and the Jacobian w.r.t. the pixels.

    Args:
        camera: the rectified rig.
        z: (N, 3) ``(u_left, v, u_right)`` pixels with disparity ``u_left - u_right > 0``.

    Returns:
        points_cam: (N, 3) metres.
        J: (N, 3, 3) ``∂c/∂z``.
    """
    z = np.asarray(z, dtype=np.float64).reshape(-1, 3)
    f, b = camera.focal_px, camera.baseline_m
    du = z[:, 0] - camera.cx_px
    dv = z[:, 1] - camera.cy_px
    d = z[:, 0] - z[:, 2]
    bd = b / d
    c = np.stack([du * bd, dv * bd, f * bd], axis=1)
    bd2 = bd / d
    J = np.zeros((z.shape[0], 3, 3))
    J[:, 0, 0] = bd - du * bd2
    J[:, 0, 2] = du * bd2
    J[:, 1, 0] = -dv * bd2
    J[:, 1, 1] = bd
    J[:, 1, 2] = dv * bd2
    J[:, 2, 0] = -f * bd2
    J[:, 2, 2] = f * bd2
    return c, J


def inverse_observe(
    camera: StereoCamera, R_map_cam: Array, p_map_cam: Array, z: Array
) -> tuple[Array, Array, Array]:
    """Map points from stereo pixels seen at pose ``(R, p)``, with Jacobians w.r.t. pose and pixels.

    ``m = R c(z) + p`` so ``∂m/∂δθ = -R [c]x``, ``∂m/∂δp = I``, ``∂m/∂z = R ∂c/∂z``.

    Returns:
        points_map: (N, 3) metres.
        J_pose: (N, 3, 6) ``∂m/∂(δθ, δp)``.
        J_z: (N, 3, 3) ``∂m/∂z``.
    """
    R = np.asarray(R_map_cam, dtype=np.float64)
    c, Jz_cam = triangulate_stereo(camera, z)
    m = c @ R.T + np.asarray(p_map_cam, dtype=np.float64).reshape(1, 3)
    n = c.shape[0]
    J_pose = np.zeros((n, 3, 6))
    for k in range(n):
        J_pose[k, :, :3] = -R @ skew(c[k])
    J_pose[:, :, 3:] = np.eye(3)
    J_z = R @ Jz_cam  # broadcast (3,3) @ (N,3,3)
    return m, J_pose, J_z


def anchored_point(params: Array, anchor_R: Array, anchor_p: Array) -> tuple[Array, Array]:
    """Map points of anchored inverse-depth landmarks and their Jacobians w.r.t. the parameters.

    ``m = R_a c_a + p_a`` with ``c_a = (α, β, 1) / ρ``, so ``∂m/∂(α, β, ρ) = R_a ∂c_a/∂(α, β, ρ)``::

        ∂c_a/∂(α, β, ρ) = [[1/ρ, 0, -α/ρ²], [0, 1/ρ, -β/ρ²], [0, 0, -1/ρ²]].

    Args:
        params: (N, 3) ``(α, β, ρ)``: normalised image coordinates in the anchor camera and inverse depth
            along its optical axis, 1/m (``ρ > 0``).
        anchor_R: (N, 3, 3) anchor camera orientations in the map.
        anchor_p: (N, 3) anchor camera centres in the map, metres.

    Returns:
        points_map: (N, 3) metres.
        J: (N, 3, 3) ``∂m/∂(α, β, ρ)``.
    """
    y = np.asarray(params, dtype=np.float64).reshape(-1, 3)
    a, b, inv = y[:, 0], y[:, 1], 1.0 / y[:, 2]
    c_a = np.stack([a * inv, b * inv, inv], axis=1)
    Jc = np.zeros((y.shape[0], 3, 3))
    Jc[:, 0, 0] = inv
    Jc[:, 1, 1] = inv
    Jc[:, 0, 2] = -a * inv * inv
    Jc[:, 1, 2] = -b * inv * inv
    Jc[:, 2, 2] = -inv * inv
    m = np.einsum("kij,kj->ki", anchor_R, c_a) + anchor_p
    return m, anchor_R @ Jc


def stereo_to_anchored(camera: StereoCamera, z: Array) -> tuple[Array, Array]:
    """Anchored inverse-depth parameters of stereo pixels in their own camera, and the (constant) Jacobian.

    ``(α, β, ρ) = ((u_l - cx)/f, (v - cy)/f, (u_l - u_r)/(f b))`` — linear in the pixels.

    Returns:
        params: (N, 3) ``(α, β, ρ)`` (ρ in 1/m).
        J: (3, 3) ``∂(α, β, ρ)/∂(u_l, v, u_r)``.
    """
    z = np.asarray(z, dtype=np.float64).reshape(-1, 3)
    f, fb = camera.focal_px, camera.focal_px * camera.baseline_m
    params = np.column_stack(
        [(z[:, 0] - camera.cx_px) / f, (z[:, 1] - camera.cy_px) / f, (z[:, 0] - z[:, 2]) / fb]
    )
    J = np.array([[1.0 / f, 0.0, 0.0], [0.0, 1.0 / f, 0.0], [1.0 / fb, 0.0, -1.0 / fb]])
    return params, J


def initial_landmarks(
    camera: StereoCamera, R_map_cam: Array, p_map_cam: Array, z: Array, inverse_depth: bool
) -> tuple[Array, Array, Array]:
    """Parameters of new landmarks from stereo pixels seen at pose ``(R, p)``, with Jacobians w.r.t. pose and pixels.

    * anchored inverse depth (``inverse_depth``): the anchor is the pose estimate ``(R̂, p̂)``,
      ``y = (α, β, ρ)`` from :func:`stereo_to_anchored` (``J_z`` constant, so the pixel term does not
      depend on the measured disparity). The true point seen from the true camera ``(R̂ exp([δθ]x),
      p̂ + δp)`` is, in the anchor frame, ``c_a = exp([δθ]x) c + R̂^T δp``, hence
      ``J_x = ∂π/∂c [-[c]x, R̂^T]`` with ``π(c) = (c_x/c_z, c_y/c_z, 1/c_z) = A h(c)``, i.e.
      ``J_x = -A ∂z/∂(δθ, δp)`` (the observation Jacobian of :func:`observe` at the new point);
    * Cartesian: ``y = m`` with ``J_x = ∂m/∂(δθ, δp)``, ``J_z = ∂m/∂z`` from :func:`inverse_observe`.

    Args:
        camera: the rectified rig.
        R_map_cam: (3, 3), p_map_cam: (3,) the camera pose in the map (the anchor of inverse-depth landmarks).
        z: (k, 3) ``(u_left, v, u_right)`` pixels with positive disparity.
        inverse_depth: anchored inverse-depth parameters (else Cartesian map points).

    Returns:
        params: (k, 3) ``y``.
        J_x: (k, 3, 6) ``∂y/∂(δθ, δp)``.
        J_z: (k, 3, 3) ``∂y/∂z``.
    """
    if inverse_depth:
        y, A = stereo_to_anchored(camera, z)
        c, _ = triangulate_stereo(camera, z)
        # π(c) = A h(c), so J_x = ∂π/∂c [-[c]x, R̂^T] = -A ∂z/∂(δθ, δp) of :func:`observe` at m.
        m = c @ R_map_cam.T + p_map_cam
        Jx = -A @ observe(camera, R_map_cam, p_map_cam, m)[1]
        Jz = np.broadcast_to(A, (z.shape[0], 3, 3))
    else:
        y, Jx, Jz = inverse_observe(camera, R_map_cam, p_map_cam, z)
    return y, Jx, Jz


def compose_pose(R: Array, p: Array, dR: Array, dt: Array) -> tuple[Array, Array, Array, Array]:
    """Pose composition ``T_map_new = T_map_old · T_old_new`` and its error-state Jacobians.

    With the relative-pose error ``dR = dR̂ exp([δφ]x)``, ``dt = dt̂ + δt`` the new pose error is, to first
    order, ``[δθ', δp'] = F [δθ, δp] + G [δφ, δt]`` with::

        F = [[dR^T, 0], [-R [dt]x, I]],   G = [[I, 0], [0, R]].

    Returns:
        R_new: (3, 3), p_new: (3,), F: (6, 6), G: (6, 6).
    """
    R = np.asarray(R, dtype=np.float64)
    dR = np.asarray(dR, dtype=np.float64)
    dt = np.asarray(dt, dtype=np.float64).reshape(3)
    R_new = R @ dR
    p_new = np.asarray(p, dtype=np.float64).reshape(3) + R @ dt
    F = np.eye(6)
    F[:3, :3] = dR.T
    F[3:, :3] = -R @ skew(dt)
    G = np.eye(6)
    G[3:, 3:] = R
    return R_new, p_new, F, G


def change_frame_jacobians(R: Array, points_cam: Array) -> tuple[Array, Array, Array]:
    """Jacobians of ``m' = R^T (m - p)`` (a map point re-expressed in the camera frame).

    Returns:
        J_theta: (N, 3, 3) ``∂m'/∂δθ = [m']x``; J_p: (3, 3) ``-R^T``; J_m: (3, 3) ``R^T``.
    """
    c = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    J_theta = np.stack([skew(ci) for ci in c]) if len(c) else np.zeros((0, 3, 3))
    return J_theta, -np.asarray(R).T, np.asarray(R).T
