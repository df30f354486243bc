"""EKF-SLAM maths for a rectified stereo camera: state, prediction, stereo update, augmentation, removal.

No I/O and no data association here (see :mod:`vision_submaps.mapping.mapper`); every function is plain numpy.
The stereo observation model, its inverses and their Jacobians are in :mod:`vision_submaps.mapping.observation`.

State and error parametrisation (written once, used everywhere in this module):
    * The nominal state is the camera pose in the local map ``T_map_cam = (R, p)`` (``R`` (3, 3),
      ``p`` (3,) metres) and ``n`` point landmarks, each stored as three parameters ``y_i`` in one of two
      parametrisations:

      - **anchored inverse depth** (the default for new landmarks): ``y = (α, β, ρ)`` relative to a fixed
        *anchor* frame ``(R_a, p_a)`` — the estimated pose of the camera that created the landmark, a constant,
        not a state variable — with ``m = R_a (α, β, 1) / ρ + p_a`` (``α, β`` the normalised image
        coordinates in the anchor camera, ``ρ`` its inverse depth, 1/m). For a rectified stereo observation
        ``α = (u_l - cx)/f``, ``β = (v - cy)/f``, ``ρ = (u_l - u_r)/(f b)`` are *linear* in the pixels, so
        the initial pixel covariance is exact and does not depend on the measured disparity (a Cartesian
        point's depth variance ``∝ 1/d⁴`` is evaluated at its own noisy disparity, which correlates each
        landmark's weight with its error and makes the filter overconfident; docs/ekf.md, "Consistency");
        the projection into a nearby camera is also nearly linear in ``ρ``;
      - **Cartesian**: ``y = m``: inverse-depth landmarks switched once their depth is well known
        (:meth:`StereoEkf.linearity_index`, :meth:`StereoEkf.to_cartesian`; the inverse-depth model is the
        less linear one when the point is seen from far away from its anchor) and the landmarks of a
        re-entered stored map (:meth:`StereoEkf.from_state`).
    * The error state is ``δx = [δθ, δp, δy_1, ..., δy_n]`` (6 + 3n,) with a *right* (camera-frame) rotation
      error and additive parameter errors::

          R = R̂ exp([δθ]x),   p = p̂ + δp,   y_i = ŷ_i + δy_i.

      The covariance ``P`` (6 + 3n, 6 + 3n) is the covariance of ``δx``; pose blocks are ordered
      ``(δθ [rad], δp [m])``.
    * The map frame is the pose of the first camera of the local map, so the first pose is exact
      (zero covariance) and the gauge is fixed.

The error-state reset after an update (``δθ`` folded into ``R̂``) is taken as identity: its first-order
correction ``I - ½[δθ]x`` is below the filter's linearisation error for the per-frame corrections seen here.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import VisionSubmapsError
from vision_submaps.core.geometry import se3, so3_exp

from .observation import anchored_point, change_frame_jacobians, compose_pose, initial_landmarks, observe

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: Size of the pose block of the error state (δθ, δp).
POSE_DIM = 6

#: Inverse depths at or below this (1/m, i.e. beyond 10^6 m) mean the landmark has no valid point.
_MIN_INV_DEPTH = 1e-6


@dataclass(frozen=True)
class UpdateResult:
    """What one batched update did."""

    nis: float  # normalised innovation squared of the whole batch, dimensionless (χ² with 3k dof)
    n_obs: int  # number of stereo observations k used


class StereoEkf:
    """EKF over the camera pose and 3D point landmarks of one local map (see the module docstring).

    Landmarks are addressed by *slot* ``0..n-1`` (their order in the state); the mapper keeps the map from
    slots to landmark ids. Removal compacts the slots (the order of the kept landmarks is preserved).
    ``params`` (n, 3) holds each landmark's state parameters, ``anchor_R`` (n, 3, 3) / ``anchor_p`` (n, 3) the
    anchors of the inverse-depth ones (a landmark created Cartesian by :meth:`augment` keeps the creating
    camera pose there too; other Cartesian landmarks have zeros) and ``inverse_depth`` (n,) which
    parametrisation each landmark uses; :attr:`landmarks` gives the map points.

    Args:
        R_map_cam: (3, 3) initial camera orientation (identity for a fresh local map).
        p_map_cam: (3,) initial camera centre, metres.
        pose_cov: (6, 6) initial pose covariance (zeros for a fresh local map).
    """

    def __init__(
        self,
        R_map_cam: Array | None = None,
        p_map_cam: Array | None = None,
        pose_cov: Array | None = None,
    ) -> None:
        self.R: Array = np.eye(3) if R_map_cam is None else np.array(R_map_cam, dtype=np.float64)
        self.p: Array = np.zeros(3) if p_map_cam is None else np.array(p_map_cam, dtype=np.float64).reshape(3)
        self.params: Array = np.zeros((0, 3))
        self.anchor_R: Array = np.zeros((0, 3, 3))
        self.anchor_p: Array = np.zeros((0, 3))
        self.inverse_depth: NDArray[np.bool_] = np.zeros(0, dtype=bool)
        self.P: Array = (
            np.zeros((POSE_DIM, POSE_DIM)) if pose_cov is None else np.array(pose_cov, dtype=np.float64)
        )
        if self.P.shape != (POSE_DIM, POSE_DIM):
            raise VisionSubmapsError(f"StereoEkf: pose covariance must be 6x6, got {self.P.shape}")

    # -- accessors ---------------------------------------------------------------------------------------

    @property
    def n_landmarks(self) -> int:
        """Number of landmarks in the state."""
        return int(self.params.shape[0])

    @property
    def landmarks(self) -> Array:
        """(n, 3) landmark positions in the map frame, metres."""
        return self.points(np.arange(self.n_landmarks, dtype=np.intp))[0]

    def points(self, slots: NDArray[np.intp]) -> tuple[Array, Array]:
        """Map points of the landmarks in ``slots`` (k, 3) and their Jacobians ``∂m/∂y`` (k, 3, 3)."""
        slots = np.asarray(slots, dtype=np.intp)
        m = self.params[slots].copy()
        J = np.broadcast_to(np.eye(3), (len(slots), 3, 3)).copy()
        inv = self.inverse_depth[slots]
        if np.any(inv):
            y = self.params[slots[inv]]
            # A landmark pushed to or beyond infinity (ρ <= 0) is kept far away (it is never predicted
            # visible, see :meth:`observe`) instead of producing infinities.
            y = np.column_stack([y[:, :2], np.maximum(y[:, 2], _MIN_INV_DEPTH)])
            m[inv], J[inv] = anchored_point(y, self.anchor_R[slots[inv]], self.anchor_p[slots[inv]])
        return m, J

    def beyond_infinity(self) -> NDArray[np.bool_]:
        """(n,) True for inverse-depth landmarks whose inverse depth is not positive (no valid point)."""
        return self._beyond_infinity(np.arange(self.n_landmarks, dtype=np.intp))

    def _beyond_infinity(self, slots: NDArray[np.intp]) -> NDArray[np.bool_]:
        """(k,) True for the landmarks in ``slots`` in inverse depth with ``ρ <= 10⁻⁶`` 1/m (no valid point)."""
        return self.inverse_depth[slots] & (self.params[slots, 2] <= _MIN_INV_DEPTH)

    @property
    def T_map_cam(self) -> Array:
        """(4, 4) current camera pose in the map."""
        return se3(self.R, self.p)

    @property
    def pose_cov(self) -> Array:
        """(6, 6) covariance of ``(δθ, δp)``."""
        return self.P[:POSE_DIM, :POSE_DIM].copy()

    def param_cov(self, slots: NDArray[np.intp]) -> Array:
        """(k, 3, 3) marginal covariances of the landmark parameters ``y`` in ``slots``."""
        idx = _state_index(np.asarray(slots, dtype=np.intp))  # (k, 3)
        return self.P[idx[:, :, None], idx[:, None, :]]

    def landmark_estimates(self, slots: NDArray[np.intp]) -> tuple[Array, Array]:
        """Map points (k, 3), metres, and their marginal covariances (k, 3, 3), m², of the landmarks in ``slots``.

        The covariance is first order, ``∂m/∂y P_yy ∂m/∂y^T``.
        """
        m, J = self.points(slots)
        return m, J @ self.param_cov(slots) @ J.transpose(0, 2, 1)

    def landmark_cov(self, slots: NDArray[np.intp]) -> Array:
        """(k, 3, 3) marginal covariances of the map points of the landmarks in ``slots``, m² (first order)."""
        return self.landmark_estimates(slots)[1]

    def cartesian_cov(self) -> Array:
        """(6 + 3n, 6 + 3n) the covariance of ``[δθ, δp, δm_1, ..., δm_n]`` (all landmarks as map points).

        ``D P D^T`` with ``D = diag(I_6, ∂m_1/∂y_1, ..., ∂m_n/∂y_n)`` (first order).
        """
        slots = np.arange(self.n_landmarks, dtype=np.intp)
        _, J = self.points(slots)
        P = self.P.copy()
        _transform_landmark_blocks(P, slots, J)
        return 0.5 * (P + P.T)

    @classmethod
    def from_state(cls, R: Array, p: Array, landmarks: Array, P: Array) -> StereoEkf:
        """A filter with Cartesian landmarks from a stored nominal state and full covariance (6 + 3n square).

        ``landmarks`` (n, 3) are map points and ``P`` is the covariance of ``[δθ, δp, δm_1, ..., δm_n]``
        (for instance :attr:`landmarks` and :meth:`cartesian_cov` of another filter).
        """
        ekf = cls(R, p)
        ekf._set_landmarks(np.array(landmarks, dtype=np.float64).reshape(-1, 3))
        P = np.array(P, dtype=np.float64)
        if P.shape != (POSE_DIM + 3 * ekf.n_landmarks,) * 2:
            raise VisionSubmapsError(
                f"StereoEkf.from_state: covariance {P.shape} does not match {ekf.n_landmarks} landmarks"
            )
        ekf.P = P
        return ekf

    def is_finite(self) -> bool:
        """True when the whole state and covariance are finite."""
        return bool(
            np.all(np.isfinite(self.R))
            and np.all(np.isfinite(self.p))
            and np.all(np.isfinite(self.params))
            and np.all(np.isfinite(self.P))
        )

    # -- prediction --------------------------------------------------------------------------------------

    def predict(self, dR: Array, dt: Array, rel_cov: Array) -> None:
        """Move the camera by the relative pose ``T_old_new = (dR, dt)`` with error covariance ``rel_cov``.

        ``rel_cov`` (6, 6) is the covariance of the relative-pose error ``(δφ, δt)`` of :func:`compose_pose`.
        Only the pose rows/columns of ``P`` change: ``P_xx ← F P_xx F^T + G Q G^T``, ``P_xm ← F P_xm``.
        """
        rel_cov = np.asarray(rel_cov, dtype=np.float64)
        if rel_cov.shape != (6, 6) or not np.all(np.isfinite(rel_cov)):
            raise VisionSubmapsError(
                "StereoEkf.predict: relative-pose covariance must be a finite 6x6 matrix"
            )
        R_new, p_new, F, G = compose_pose(self.R, self.p, dR, dt)
        P = self.P
        P[:POSE_DIM, POSE_DIM:] = F @ P[:POSE_DIM, POSE_DIM:]
        P[POSE_DIM:, :POSE_DIM] = P[:POSE_DIM, POSE_DIM:].T
        Pxx = F @ P[:POSE_DIM, :POSE_DIM] @ F.T + G @ rel_cov @ G.T
        P[:POSE_DIM, :POSE_DIM] = 0.5 * (Pxx + Pxx.T)
        self.R, self.p = _orthonormalise(R_new), p_new

    def inflate_pose(self, extra_cov: Array) -> None:
        """Add ``extra_cov`` (6, 6) to the pose covariance (recovery after a lost or doubtful prediction)."""
        self.P[:POSE_DIM, :POSE_DIM] += np.asarray(extra_cov, dtype=np.float64)

    def inflate_landmarks(self, slots: NDArray[np.intp], extra_cov: Array) -> None:
        """Add ``extra_cov`` (k, 3, 3), each PSD, to the marginal covariance of each landmark's parameters.

        Adding a PSD block to a diagonal block keeps ``P`` positive semi-definite; cross-covariances are
        unchanged.
        """
        slots = np.asarray(slots, dtype=np.intp)
        extra = np.asarray(extra_cov, dtype=np.float64).reshape(-1, 3, 3)
        for idx, block in zip(_state_index(slots), extra, strict=True):
            self.P[np.ix_(idx, idx)] += 0.5 * (block + block.T)

    # -- observations ------------------------------------------------------------------------------------

    def observe(self, camera: StereoCamera, slots: NDArray[np.intp]) -> tuple[Array, Array, Array, Array]:
        """Predicted measurements of the landmarks in ``slots`` and their Jacobians w.r.t. the error state.

        Returns:
            z: (k, 3) predicted ``(u_left, v, u_right)``, pixels.
            H_pose: (k, 3, 6) ``∂z/∂(δθ, δp)``.
            H_point: (k, 3, 3) ``∂z/∂y`` w.r.t. each landmark's own parameters (``∂z/∂m ∂m/∂y``).
            points_cam: (k, 3) the points in the left camera frame, metres; a landmark beyond infinity
                (:meth:`beyond_infinity`) gets ``(0, 0, -1)`` so that it is never in front of the camera.
        """
        slots = np.asarray(slots, dtype=np.intp)
        m, J = self.points(slots)
        z, H_pose, H_m, c = observe(camera, self.R, self.p, m)
        bad = self._beyond_infinity(slots)
        if np.any(bad):
            c[bad] = (0.0, 0.0, -1.0)
        return z, H_pose, H_m @ J, c

    def innovation_cov_blocks(
        self, slots: NDArray[np.intp], H_pose: Array, H_point: Array, meas_cov: Array
    ) -> Array:
        """Per-landmark innovation covariances ``S_i = H_i P H_i^T + R`` (k, 3, 3) without the cross terms."""
        slots = np.asarray(slots, dtype=np.intp)
        P = self.P
        Pxx = P[:POSE_DIM, :POSE_DIM]
        cols = POSE_DIM + 3 * slots[:, None] + np.arange(3)[None, :]  # (k, 3)
        Pxm = P[:POSE_DIM][:, cols].transpose(1, 0, 2)  # (k, 6, 3)
        Pmm = P[cols[:, :, None], cols[:, None, :]]  # (k, 3, 3)
        HpT = H_pose.transpose(0, 2, 1)
        HmT = H_point.transpose(0, 2, 1)
        cross = H_pose @ Pxm @ HmT
        S = H_pose @ Pxx @ HpT + cross + cross.transpose(0, 2, 1) + H_point @ Pmm @ HmT + meas_cov
        return S

    def joint_terms(
        self, slots: NDArray[np.intp], H_pose: Array, H_point: Array, meas_cov: Array
    ) -> tuple[Array, Array]:
        """``P H^T`` (6 + 3n, 3k) and the joint innovation covariance ``S`` (3k, 3k) of a batch.

        ``H`` is never formed: each observation touches only the pose and its own landmark, so
        ``P H^T = P[:, pose] H_pose^T + P[:, m_i] H_point_i^T`` (one gather of ``3k`` columns).
        """
        slots = np.asarray(slots, dtype=np.intp)
        k = slots.shape[0]
        P = self.P
        N = P.shape[0]
        cols = (POSE_DIM + 3 * slots[:, None] + np.arange(3)[None, :]).reshape(-1)
        Hp = H_pose.reshape(3 * k, POSE_DIM)
        PHt = P[:, :POSE_DIM] @ Hp.T  # (N, 3k)
        Pm = P[:, cols].reshape(N, k, 3)
        PHt += np.einsum("nkj,kij->nki", Pm, H_point).reshape(N, 3 * k)
        rows_m = PHt[cols].reshape(k, 3, 3 * k)
        S = Hp @ PHt[:POSE_DIM] + np.einsum("kij,kjc->kic", H_point, rows_m).reshape(3 * k, 3 * k)
        S = 0.5 * (S + S.T)
        S += np.kron(np.eye(k), meas_cov)
        return PHt, S

    def update(self, slots: NDArray[np.intp], innovation: Array, PHt: Array, S: Array) -> UpdateResult:
        """Batched EKF update ``δx = P H^T S^-1 ν``, ``P ← P - P H^T S^-1 H P``.

        Args:
            slots: (k,) landmark slots observed (only used for the size check).
            innovation: (k, 3) ``z - ẑ``, pixels.
            PHt: (6 + 3n, 3k) from :meth:`joint_terms`.
            S: (3k, 3k) from :meth:`joint_terms`.

        Raises:
            VisionSubmapsError: when ``S`` is not positive definite or the result is not finite (the
                state is left unchanged).
        """
        k = int(np.asarray(slots).shape[0])
        if k == 0:
            return UpdateResult(nis=0.0, n_obs=0)
        nu = np.asarray(innovation, dtype=np.float64).reshape(3 * k)
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError as exc:
            raise VisionSubmapsError(
                "StereoEkf.update: innovation covariance is not positive definite"
            ) from exc
        # L^-1 explicitly (3k x 3k, cheap) turns the (3k x N) triangular solve into one GEMM, which is about
        # twice as fast; S = H P H^T + R is well conditioned because R is added.
        L_inv = scipy.linalg.solve_triangular(L, np.eye(3 * k), lower=True, check_finite=False)
        W = L_inv @ PHt.T  # (3k, N) = L^-1 H P
        y = L_inv @ nu
        dx = W.T @ y
        # W^T W is computed by SYRK (numpy detects the A^T A pattern), hence exactly symmetric, and subtracted
        # in place: P stays exactly symmetric without a separate symmetrisation and without N x N temporaries
        # beyond one product.
        WtW = W.T @ W
        if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(WtW))):
            raise VisionSubmapsError("StereoEkf.update: non-finite correction")
        np.subtract(self.P, WtW, out=self.P)
        self.R = _orthonormalise(self.R @ so3_exp(dx[:3]))
        self.p = self.p + dx[3:6]
        self.params = self.params + dx[POSE_DIM:].reshape(-1, 3)
        return UpdateResult(nis=float(y @ y), n_obs=k)

    # -- map management ----------------------------------------------------------------------------------

    def augment(
        self, camera: StereoCamera, z: Array, meas_cov: Array, inverse_depth: bool = True
    ) -> NDArray[np.intp]:
        """Add landmarks initialised from stereo pixels ``z`` (k, 3) seen from the current pose.

        The new blocks are ``P_yy = J_x P_xx J_x^T + J_z R J_z^T`` and ``P_y· = J_x P_x·`` (full
        cross-covariance) with ``J_x = ∂y/∂(δθ, δp)`` and ``J_z = ∂y/∂z`` from
        :func:`vision_submaps.mapping.observation.initial_landmarks` (anchored inverse depth with the current
        pose estimate as anchor when ``inverse_depth``, else Cartesian).

        Returns:
            (k,) the slots of the new landmarks.
        """
        z = np.asarray(z, dtype=np.float64).reshape(-1, 3)
        k = z.shape[0]
        n0 = self.n_landmarks
        if k == 0:
            return np.zeros(0, dtype=np.intp)
        if not np.all(np.isfinite(z)) or np.any(z[:, 0] - z[:, 2] <= 0):
            raise VisionSubmapsError("StereoEkf.augment: non-finite pixels or non-positive disparity")
        y, Jx, Jz = initial_landmarks(camera, self.R, self.p, z, inverse_depth)
        if not np.all(np.isfinite(y)) or not np.all(np.isfinite(Jx)):
            raise VisionSubmapsError(
                "StereoEkf.augment: non-finite landmark initialisation (zero disparity?)"
            )
        N = self.P.shape[0]
        Jx_flat = Jx.reshape(3 * k, POSE_DIM)
        cross = Jx_flat @ self.P[:POSE_DIM, :]  # (3k, N)
        Pnn = Jx_flat @ self.P[:POSE_DIM, :POSE_DIM] @ Jx_flat.T
        meas = Jz @ meas_cov @ Jz.transpose(0, 2, 1)
        for i in range(k):  # block-diagonal pixel term, one 3x3 block per new landmark
            Pnn[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] += meas[i]
        P_new = np.empty((N + 3 * k, N + 3 * k))
        P_new[:N, :N] = self.P
        P_new[N:, :N] = cross
        P_new[:N, N:] = cross.T
        P_new[N:, N:] = 0.5 * (Pnn + Pnn.T)
        self.P = P_new
        self.params = np.vstack([self.params, y])
        self.anchor_R = np.concatenate([self.anchor_R, np.broadcast_to(self.R, (k, 3, 3))])
        self.anchor_p = np.vstack([self.anchor_p, np.broadcast_to(self.p, (k, 3))])
        self.inverse_depth = np.concatenate([self.inverse_depth, np.full(k, inverse_depth)])
        return np.arange(n0, n0 + k, dtype=np.intp)

    def remove(self, slots: NDArray[np.intp]) -> None:
        """Delete the landmarks in ``slots`` (marginalisation: drop their rows and columns)."""
        slots = np.unique(np.asarray(slots, dtype=np.intp))
        if slots.size == 0:
            return
        keep_lm = np.ones(self.n_landmarks, dtype=bool)
        keep_lm[slots] = False
        keep = np.flatnonzero(np.concatenate([np.ones(POSE_DIM, dtype=bool), np.repeat(keep_lm, 3)]))
        self.P = self.P[keep][:, keep]  # rows, then columns: a few times faster than np.ix_ of two masks
        self.params, self.inverse_depth = self.params[keep_lm], self.inverse_depth[keep_lm]
        self.anchor_R, self.anchor_p = self.anchor_R[keep_lm], self.anchor_p[keep_lm]

    def linearity_index(self, slots: NDArray[np.intp]) -> Array:
        """Linearity index of inverse-depth landmarks seen from the current camera (Civera et al., T-RO 2008).

        ``L = 4 σ_Z |cos a| / d`` with ``σ_Z = σ_ρ / ρ²`` the std of the point's depth along the anchor's
        *optical axis* (``ρ`` is the inverse depth along that axis), ``d`` the distance of the point from the
        current camera and ``a`` the angle between the anchor ray and the current ray. Civera et al. take the
        std along the anchor *ray*, ``σ_ρ ‖(α, β, 1)‖ / ρ²``, so their index is ``‖(α, β, 1)‖`` times this
        one (1 on the axis, about 1.4 in the corners of a 640x480 image at f = 400 px) and the switch at a
        given threshold comes slightly earlier off the axis here; docs/ekf.md ("State and parametrisation")
        gives the measured consistency of both. Seen from its anchor, ``L = 4 σ_ρ / (ρ ‖(α, β, 1)‖)``.
        Cartesian landmarks get 0, landmarks beyond infinity ∞.

        Returns:
            (k,) dimensionless.
        """
        slots = np.asarray(slots, dtype=np.intp)
        out = np.zeros(len(slots))
        beyond = self._beyond_infinity(slots)
        inv = self.inverse_depth[slots] & ~beyond
        if np.any(inv):
            s = slots[inv]
            m, _ = self.points(s)
            rho = self.params[s, 2]
            var_rho = self.P[POSE_DIM + 3 * s + 2, POSE_DIM + 3 * s + 2]
            sigma_z = np.sqrt(np.maximum(var_rho, 0.0)) / rho**2
            ray_a, ray_c = m - self.anchor_p[s], m - self.p
            d = np.linalg.norm(ray_c, axis=1)
            cos_a = np.einsum("ki,ki->k", ray_a, ray_c) / np.maximum(np.linalg.norm(ray_a, axis=1) * d, 1e-12)
            out[inv] = 4.0 * sigma_z * np.abs(cos_a) / np.maximum(d, 1e-12)
        out[beyond] = np.inf
        return out

    def to_cartesian(self, slots: NDArray[np.intp]) -> None:
        """Re-parametrise inverse-depth landmarks as map points: ``y ← m(y)``, ``P ← D P D^T`` on their rows.

        ``D`` is the identity except ``∂m/∂y`` on the blocks of ``slots`` (first order); Cartesian landmarks in
        ``slots`` are left as they are.
        """
        slots = np.asarray(slots, dtype=np.intp)
        slots = slots[self.inverse_depth[slots]]
        if len(slots) == 0:
            return
        m, J = self.points(slots)
        _transform_landmark_blocks(self.P, slots, J)
        self.params[slots] = m
        self.anchor_R[slots] = 0.0
        self.anchor_p[slots] = 0.0
        self.inverse_depth[slots] = False

    def _set_landmarks(
        self,
        params: Array,
        anchor_R: Array | None = None,
        anchor_p: Array | None = None,
        inverse_depth: NDArray[np.bool_] | None = None,
    ) -> None:
        """Replace the landmark parameters (Cartesian when no anchors are given); ``P`` is left alone."""
        n = params.shape[0]
        self.params = params
        self.anchor_R = np.zeros((n, 3, 3)) if anchor_R is None else anchor_R
        self.anchor_p = np.zeros((n, 3)) if anchor_p is None else anchor_p
        self.inverse_depth = np.zeros(n, dtype=bool) if inverse_depth is None else inverse_depth

    def reanchor(self, slots: NDArray[np.intp]) -> StereoEkf:
        """A new filter whose map frame is the current camera, holding the landmarks in ``slots``.

        A landmark's map point becomes ``m' = R^T (m - p)``. A Cartesian landmark's parameters are ``m'``; an
        inverse-depth landmark keeps its parameters with its anchor moved into the new frame,
        ``(R̂^T R_a, R̂^T (p_a - p̂))``. With ``G = (∂m'/∂y')^-1`` (``I`` for Cartesian, ``(R̂^T ∂m/∂y)^-1``
        for inverse depth) the Jacobian of the new parameters is
        ``∂y'/∂(δθ, δp, δy) = G [[m']x, -R^T, R^T ∂m/∂y]`` (:func:`change_frame_jacobians`), and their joint
        covariance is ``J P_sub J^T`` over the joint covariance of the pose and those landmarks. The new camera
        pose is the identity with zero covariance and zero cross-covariance (it *is* the new frame).
        """
        slots = np.asarray(slots, dtype=np.intp)
        k = slots.shape[0]
        m, J_my = self.points(slots)
        m_new = (m - self.p) @ self.R
        inv = self.inverse_depth[slots]
        G = np.broadcast_to(np.eye(3), (k, 3, 3)).copy()
        if np.any(inv):
            G[inv] = np.linalg.inv(self.R.T @ J_my[inv])
        idx = np.concatenate([np.arange(POSE_DIM), _state_index(slots).reshape(-1)]).astype(np.intp)
        P_sub = self.P[np.ix_(idx, idx)]
        J_theta, J_p, J_m = change_frame_jacobians(self.R, m_new)
        J = np.zeros((3 * k, POSE_DIM + 3 * k))
        for i in range(k):
            J[3 * i : 3 * i + 3, :3] = G[i] @ J_theta[i]
            J[3 * i : 3 * i + 3, 3:6] = G[i] @ J_p
            J[3 * i : 3 * i + 3, POSE_DIM + 3 * i : POSE_DIM + 3 * i + 3] = G[i] @ J_m @ J_my[i]
        P_mm = J @ P_sub @ J.T
        P_new = np.zeros((POSE_DIM + 3 * k, POSE_DIM + 3 * k))
        P_new[POSE_DIM:, POSE_DIM:] = 0.5 * (P_mm + P_mm.T)
        params = np.where(inv[:, None], self.params[slots], m_new)
        anchor_R = np.where(inv[:, None, None], self.R.T @ self.anchor_R[slots], 0.0)
        anchor_p = np.where(inv[:, None], (self.anchor_p[slots] - self.p) @ self.R, 0.0)
        out = StereoEkf.from_state(np.eye(3), np.zeros(3), m_new, P_new)
        out._set_landmarks(params, anchor_R, anchor_p, inv.copy())
        return out

    def set_pose(self, R_map_cam: Array, p_map_cam: Array, pose_cov: Array, clear_cross: bool = True) -> None:
        """Overwrite the camera pose and its covariance (relocalisation); cross-covariances are zeroed."""
        self.R = _orthonormalise(np.asarray(R_map_cam, dtype=np.float64))
        self.p = np.asarray(p_map_cam, dtype=np.float64).reshape(3).copy()
        if clear_cross:
            self.P[:POSE_DIM, POSE_DIM:] = 0.0
            self.P[POSE_DIM:, :POSE_DIM] = 0.0
        self.P[:POSE_DIM, :POSE_DIM] = 0.5 * (pose_cov + np.asarray(pose_cov).T)


def _state_index(slots: NDArray[np.intp]) -> NDArray[np.intp]:
    """(k, 3) error-state indices of landmark slots."""
    return (POSE_DIM + 3 * slots[:, None] + np.arange(3)[None, :]).astype(np.intp)


def _transform_landmark_blocks(P: Array, slots: NDArray[np.intp], J: Array) -> None:
    """``P ← D P D^T`` in place, with ``D`` the identity except the blocks ``J`` (k, 3, 3) of ``slots`` (k,).

    Only the 3k rows and 3k columns of the landmarks change: first their rows ``J_i P[y_i, :]``, then their
    columns ``P[:, y_i] J_i^T`` (batched (k, 3, 3) @ (k, 3, N) matrix products).
    """
    k, N = len(slots), P.shape[0]
    if k == 0:
        return
    idx: NDArray[np.intp] | slice = _state_index(slots).reshape(-1)
    if slots[-1] - slots[0] == k - 1 and np.all(np.diff(slots) == 1):  # a run of slots: views, no gathers
        idx = slice(POSE_DIM + 3 * int(slots[0]), POSE_DIM + 3 * int(slots[0]) + 3 * k)
    P[idx] = (J @ P[idx].reshape(k, 3, N)).reshape(3 * k, N)
    # Columns as rows: (P[:, y_i] J_i^T)^T = J_i P[:, y_i]^T, the same contiguous (k, 3, N) product.
    cols_t = np.ascontiguousarray(P[:, idx].T).reshape(k, 3, N)
    P[:, idx] = (J @ cols_t).reshape(3 * k, N).T


def _orthonormalise(R: Array) -> Array:
    """The nearest rotation (SVD) — removes the round-off drift of repeated multiplications."""
    U, _, Vt = np.linalg.svd(R)
    Rn = U @ Vt
    if np.linalg.det(Rn) < 0:
        U[:, -1] *= -1
        Rn = U @ Vt
    return Rn
