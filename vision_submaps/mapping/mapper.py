"""The map stage: an EKF-SLAM local map fed by stereo region landmarks (paper Sec. III-A).

Per frame (:meth:`LocalMapper.process`):

1. **Prediction** from stereo visual odometry against the previous frame (:mod:`vision_submaps.mapping.odometry`): it
   gives the predicted pose, and its covariance sets the association gates; the filter's prediction noise is
   the motion model's ``diag(σ_ω² Δt², σ_v² Δt²)`` (``odometry_gates_only``), because the odometry is computed
   from the pixels of this frame and the previous one, which the update and the map use too (counting them
   twice made the stage overconfident; docs/ekf.md). When the odometry fails (few matches, low inlier ratio,
   implausible jump) the constant-velocity prediction is used instead (``vo_ok`` False).
2. **Data association**: every map landmark is predicted into the frame; an observation is a candidate for a
   landmark when the Mahalanobis distance of its stereo innovation passes the χ²(3) gate and its descriptor
   is close; among candidates the pair must be the mutual best by descriptor distance and pass a ratio test
   against the second-best candidate. Small batches, and every batch after a constant-velocity prediction,
   are checked by P3P RANSAC against the landmark positions. The batch is then checked for *joint
   compatibility*: while the joint NIS exceeds its χ²(3k) bound the pair with the largest conditional
   (leave-one-out) Mahalanobis distance is dropped. This is the batch data association whose output drives
   the covisibility graph.
3. **Update**: one batched EKF update with the associated observations (at most ``max_update_obs``).
4. **Recovery**: when almost nothing was associated, the frame is registered against the whole local map by
   descriptor matching + P3P RANSAC; on success the camera pose is reset (``recovered`` True) and the
   association is run again.
5. **Map management**: unassociated observations that are unambiguous (not a candidate of any landmark) with
   enough stereo parallax (``min_init_parallax_rad``) become new landmarks with full cross-covariance. A
   landmark is removed when it was predicted visible in at least ``removal_min_visible`` frames (after the one
   that created it) and found in less than ``removal_min_found_ratio`` of them. The map is capped at
   ``max_landmarks``: the weakest landmarks (not seen in this frame first, then lowest found/visible ratio,
   then fewest detections) go.
   New landmarks are anchored inverse-depth points (:mod:`vision_submaps.mapping.ekf`): their initial covariance is
   exact in the pixels and does not depend on the measured disparity. A re-observed landmark whose linearity
   index (Civera et al., T-RO 2008) is below ``cartesian_linearity_index`` is switched to a Cartesian point. (Cartesian landmarks,
   ``inverse_depth=False``, instead get their initial pixel covariance re-evaluated at the independent disparity
   of their first re-observation, :meth:`LocalMapper._recheck_initial_cov`.)

Local maps (for the area detector): :meth:`LocalMapper.start_new_map` closes the current map and opens one
whose frame is the current camera, carrying landmarks over; :meth:`LocalMapper.switch_to_map` re-enters a
closed map. Landmark ids are unique over the mapper's life; a carried landmark keeps its id.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import ConfigError, VisionSubmapsError
from vision_submaps.core.geometry import se3_inverse
from vision_submaps.core.types import StereoLandmarks

from .ekf import StereoEkf, compose_pose, triangulate_stereo
from .odometry import (
    OdometryConfig,
    OdometryResult,
    constant_velocity_motion,
    estimate_relative_pose,
    match_descriptors,
    ransac_pnp,
    register_to_points,
    stereo_measurements,
)

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]
IdArray = NDArray[np.int64]

try:  # optional: small dense algebra is several times faster with one BLAS thread
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl ships with scikit-learn
    ThreadpoolController = None


@dataclass(frozen=True)
class MapperConfig:
    """Settings of the EKF local map stage."""

    pixel_sigma_px: float = 0.3  # std of each stereo measurement coordinate (u_left, v, u_right), pixels
    gate_probability: float = 0.99  # χ²(3) individual-compatibility gate on the stereo innovation
    joint_probability: float = 0.99  # χ²(3k) joint-compatibility bound on the associated batch
    max_descriptor_dist: float = 0.5  # largest L2 distance between unit RootSIFT descriptors to associate
    ratio_test: float = 0.9  # best / second-best descriptor distance among gated candidates (1 disables)
    image_margin_px: float = 2.0  # a landmark is predicted visible when it projects this far inside the image
    min_depth_m: float = 0.1  # landmarks closer than this to the camera are not predicted visible, metres
    # Observations whose stereo parallax (baseline / depth = disparity / focal length) is below this create no
    # landmarks, radians: 0.015 is 6 px of disparity at f = 400 px (8 m at a 0.12 m baseline), 3.4 px at
    # f = 229 px; an angle, so the same points are mapped whatever the image resolution.
    min_init_parallax_rad: float = 0.015
    max_new_per_frame: int = 40  # at most this many landmarks created per frame (best quality first)
    max_landmarks: int = 200  # cap on the landmarks of the active local map
    removal_min_visible: int = 5  # frames predicted visible before the removal rule applies
    removal_min_found_ratio: float = 0.5  # found / predicted-visible below this removes the landmark
    min_update_matches: int = 1  # fewer associations: no update (predict only)
    max_update_obs: int = 50  # at most this many associations enter the update (seeded random subset; 0: all)
    recover_below_matches: int = 6  # fewer associations (with landmarks in view): try relocalisation
    ransac_check_below: int = 20  # smaller batches (and all after constant velocity) get a P3P RANSAC check
    # The odometry covariance only sets the association gates; the prediction noise is the motion model's.
    odometry_gates_only: bool = True
    inverse_depth: bool = True  # new landmarks in anchored inverse depth (False: Cartesian map points)
    # Re-observed inverse-depth landmarks whose linearity index (Civera et al. 2008) is below this become
    # Cartesian points (0 keeps them in inverse depth).
    cartesian_linearity_index: float = 0.1
    # Cartesian landmarks: re-evaluate the initial pixel covariance at the first re-observation.
    recheck_init_cov: bool = True
    cv_rot_sigma_rad_s: float = 0.5  # constant-velocity angular-velocity noise σ_ω, rad/s
    cv_trans_sigma_m_s: float = 0.5  # constant-velocity linear-velocity noise σ_v, m/s
    blas_threads: int = 1  # BLAS threads while processing a frame (0 leaves the process setting alone)
    # Frame-to-frame odometry settings; its pixel_sigma_px is replaced by ours.
    odometry: OdometryConfig = field(default_factory=OdometryConfig)

    def __post_init__(self) -> None:
        for name in ("gate_probability", "joint_probability"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ConfigError(f"MapperConfig.{name}={getattr(self, name)} must be in (0, 1)")
        if self.pixel_sigma_px <= 0:
            raise ConfigError(f"MapperConfig.pixel_sigma_px={self.pixel_sigma_px} must be > 0")
        if not self.min_init_parallax_rad >= 0.0:
            raise ConfigError(f"MapperConfig.min_init_parallax_rad={self.min_init_parallax_rad} must be >= 0")
        if self.max_landmarks < 1 or self.max_new_per_frame < 0:
            raise ConfigError("MapperConfig: max_landmarks must be >= 1 and max_new_per_frame >= 0")
        if not 0.0 < self.ratio_test <= 1.0:
            raise ConfigError(f"MapperConfig.ratio_test={self.ratio_test} must be in (0, 1]")


@dataclass(frozen=True)
class FrameTimes:
    """Wall-clock time of each step of one frame, milliseconds."""

    odometry_ms: float  # visual odometry (matching, RANSAC, refinement)
    predict_ms: float  # EKF prediction
    associate_ms: float  # prediction of landmarks, gating, descriptor choice, joint compatibility
    update_ms: float  # EKF update
    manage_ms: float  # removal, initialisation, pruning
    total_ms: float  # the whole frame


@dataclass(frozen=True)
class MapFrame:
    """Output of the map stage for one frame.

    Attributes:
        frame_index: index of the frame in the sequence.
        timestamp_s: its time, seconds.
        map_id: id of the active local map.
        T_map_cam: (4, 4) left camera pose in the local map frame.
        pose_cov: (6, 6) covariance of the pose error ``(δθ rad, δp m)``, right perturbation
            ``R = R̂ exp([δθ]x)``, ``p = p̂ + δp``.
        T_world_cam: (4, 4) left camera in the world frame (``T_world_map @ T_map_cam``; the world is the
            first local map's frame unless the mapper was given another ``T_world_map``).
        matched_ids: (k,) int64 ids of the map landmarks associated in this frame (drives the covisibility
            graph, paper Eq. (3)).
        matched_obs_index: (k,) int64 indices of the associated observations in the frame's landmarks.
        new_ids: (j,) int64 ids of landmarks created from this frame.
        new_obs_index: (j,) int64 indices of the observations that created them.
        removed_ids: (r,) int64 ids of landmarks removed in this frame.
        n_landmarks: landmarks in the local map after this frame.
        n_matched: ``len(matched_ids)``.
        n_visible: landmarks predicted visible in this frame.
        vo_ok: visual odometry gave the prediction (False: constant velocity).
        predicted_only: no update was made (nothing associated).
        recovered: the pose was reset by relocalisation against the local map.
        times: per-step times.
    """

    frame_index: int
    timestamp_s: float
    map_id: int
    T_map_cam: Array
    pose_cov: Array
    T_world_cam: Array
    matched_ids: IdArray
    matched_obs_index: IdArray
    new_ids: IdArray
    new_obs_index: IdArray
    removed_ids: IdArray
    n_landmarks: int
    n_matched: int
    n_visible: int
    vo_ok: bool
    predicted_only: bool
    recovered: bool
    times: FrameTimes


@dataclass(frozen=True)
class MapLandmarks:
    """The current landmark estimates of a local map.

    Attributes:
        ids: (n,) int64 landmark ids.
        position_map_m: (n, 3) positions in the local map frame, metres.
        cov_m2: (n, 3, 3) marginal covariances, m².
        descriptor: (n, D) float32 unit descriptors (of the latest association).
        n_found: (n,) int64 frames in which the landmark was associated (not counting its creation).
        n_visible: (n,) int64 frames in which it was predicted visible (not counting its creation).
    """

    ids: IdArray
    position_map_m: Array
    cov_m2: Array
    descriptor: NDArray[np.float32]
    n_found: IdArray
    n_visible: IdArray


@dataclass(frozen=True)
class LocalMapState:
    """Everything needed to re-enter a closed local map.

    Attributes:
        map_id: id of the local map.
        T_world_map: (4, 4) the map frame in the world.
        R_map_cam: (3, 3), p_map_cam: (3,) the camera pose in the map when the map was closed.
        landmarks_m: (n, 3) landmark positions in the map frame, metres.
        P: (6 + 3n, 6 + 3n) full covariance of the pose error and the landmark points ``[δθ, δp, δm_1, ...]``
            (pose first; every landmark as a Cartesian map point, see :meth:`StereoEkf.cartesian_cov`).
        ids: (n,) int64, descriptor: (n, D) float32, n_found: (n,) int64, n_visible: (n,) int64,
        last_found: (n,) int64 frame index of the latest association (-1 never).
        frame_index: the last frame processed in this map.
    """

    map_id: int
    T_world_map: Array
    R_map_cam: Array
    p_map_cam: Array
    landmarks_m: Array
    P: Array
    ids: IdArray
    descriptor: NDArray[np.float32]
    n_found: IdArray
    n_visible: IdArray
    last_found: IdArray
    frame_index: int


@dataclass(frozen=True)
class _Association:
    slots: NDArray[np.intp]  # (k,) associated landmark slots
    obs: NDArray[np.intp]  # (k,) associated observation indices
    candidate_obs: NDArray[np.bool_]  # (n_obs,) gated & descriptor-close to some landmark
    visible_slots: NDArray[np.intp]  # landmarks predicted visible
    innovation: Array  # (k, 3) z - ẑ of the associations, pixels
    PHt: Array  # (N, 3k) P H^T of the associations
    S: Array  # (3k, 3k) their joint innovation covariance


class LocalMapper:
    """EKF-SLAM local mapping of stereo region landmarks.

    Args:
        camera: the rectified rig (see :meth:`StereoCamera.from_rig`).
        config: stage settings.
        T_world_map: (4, 4) pose of the first local map in the world (default identity).
    """

    def __init__(
        self, camera: StereoCamera, config: MapperConfig | None = None, T_world_map: Array | None = None
    ):
        self.camera = camera
        self.config = config if config is not None else MapperConfig()
        self._meas_cov = self.config.pixel_sigma_px**2 * np.eye(3)
        # Found once: looking the BLAS libraries up costs milliseconds, limiting them microseconds.
        use_limit = ThreadpoolController is not None and self.config.blas_threads > 0
        self._threadpools = ThreadpoolController() if use_limit else None
        # One pixel-noise knob for the whole stage: the odometry uses the mapper's.
        self._odo_cfg = dataclasses.replace(self.config.odometry, pixel_sigma_px=self.config.pixel_sigma_px)
        # The initial-covariance re-check applies to Cartesian landmarks only (the inverse-depth pixel term is
        # exact); without it no creation pixels are kept.
        self._recheck = self.config.recheck_init_cov and not self.config.inverse_depth
        self._gate = float(chi2.ppf(self.config.gate_probability, 3))
        self._next_id = 0
        self._next_map_id = 1
        self.map_id = 0
        self.T_world_map: Array = (
            np.eye(4) if T_world_map is None else np.asarray(T_world_map, dtype=np.float64)
        )
        # Per-landmark bookkeeping, aligned with the filter's landmark slots.
        self._ids: IdArray = np.zeros(0, dtype=np.int64)
        self._desc: NDArray[np.float32] = np.zeros((0, 0), dtype=np.float32)
        self._n_found: IdArray = np.zeros(0, dtype=np.int64)
        self._n_vis: IdArray = np.zeros(0, dtype=np.int64)
        self._last_found: IdArray = np.zeros(0, dtype=np.int64)
        self._reset_map(StereoEkf())
        self._prev_frame: StereoLandmarks | None = None
        self._prev_time: float | None = None
        self._last_motion: Array = np.eye(4)  # T_prev_cur of the last frame step (posterior)
        self._last_dt: float = 0.0
        self._last_frame_index = -1
        self._started = False

    # -- public accessors -------------------------------------------------------------------------------

    @property
    def T_map_cam(self) -> Array:
        """(4, 4) current camera pose in the active local map."""
        return self.ekf.T_map_cam

    @property
    def pose_cov(self) -> Array:
        """(6, 6) current pose covariance ``(δθ, δp)``."""
        return self.ekf.pose_cov

    @property
    def n_landmarks(self) -> int:
        """Landmarks in the active local map."""
        return self.ekf.n_landmarks

    def landmark_ids(self) -> IdArray:
        """(n,) int64 ids of the landmarks of the active local map."""
        return self._ids.copy()

    def landmark_positions(self) -> Array:
        """(n, 3) landmark positions in the active local map frame, metres (order of :meth:`landmark_ids`)."""
        return self.ekf.landmarks.copy()

    def landmark_descriptors(self) -> NDArray[np.float32]:
        """(n, D) float32 landmark descriptors (order of :meth:`landmark_ids`)."""
        return self._desc.copy()

    def landmarks(self) -> MapLandmarks:
        """All current landmark estimates of the active local map."""
        position, cov = self.ekf.landmark_estimates(np.arange(self.n_landmarks, dtype=np.intp))
        return MapLandmarks(
            ids=self._ids.copy(),
            position_map_m=position,
            cov_m2=cov,
            descriptor=self._desc.copy(),
            n_found=self._n_found.copy(),
            n_visible=self._n_vis.copy(),
        )

    # -- local maps -------------------------------------------------------------------------------------

    def close_map(self) -> LocalMapState:
        """The stored state of the active local map (the mapper keeps running in it)."""
        e = self.ekf
        return LocalMapState(
            map_id=self.map_id,
            T_world_map=self.T_world_map.copy(),
            R_map_cam=e.R.copy(),
            p_map_cam=e.p.copy(),
            landmarks_m=e.landmarks,
            P=e.cartesian_cov(),
            ids=self._ids.copy(),
            descriptor=self._desc.copy(),
            n_found=self._n_found.copy(),
            n_visible=self._n_vis.copy(),
            last_found=self._last_found.copy(),
            frame_index=self._last_frame_index,
        )

    def start_new_map(self, carry_ids: IdArray | None = None) -> LocalMapState:
        """Close the active map and open a new one whose frame is the current camera pose.

        The carried landmarks are re-expressed in the new frame, ``m' = R^T (m - p)``; their covariance is
        ``J P J^T`` over the joint (pose, carried landmarks) covariance with ``J = ∂m'/∂(δθ, δp, m)``; the new
        camera pose is exact (zero covariance, zero cross-covariance). Their counters are kept.

        Args:
            carry_ids: ids of landmarks of the active map to carry over (unknown ids raise); None carries none.

        Returns:
            The closed map's state (for :meth:`switch_to_map`).
        """
        closed = self.close_map()
        carry = np.zeros(0, dtype=np.int64) if carry_ids is None else np.asarray(carry_ids, dtype=np.int64)
        slots = self._slots_of(carry)
        new_ekf = self.ekf.reanchor(slots)
        ids, desc = self._ids[slots], self._desc[slots]
        n_found, n_vis, last_found = self._n_found[slots], self._n_vis[slots], self._last_found[slots]
        self.T_world_map = self.T_world_map @ self.ekf.T_map_cam
        self.map_id = self._next_map_id
        self._next_map_id += 1
        self._reset_map(new_ekf)
        self._ids, self._desc, self._n_found, self._n_vis = ids, desc, n_found, n_vis
        self._last_found = last_found
        logger.info("started local map %d carrying %d landmarks", self.map_id, len(slots))
        return closed

    def switch_to_map(
        self, state: LocalMapState, T_stored_current: Array, rel_cov: Array | None = None
    ) -> LocalMapState:
        """Close the active map and re-enter a stored one.

        The camera pose in the stored map is ``T_stored_current @ T_current_cam``; its covariance is
        ``F Σ_rel F^T + G P_cam G^T`` (:func:`vision_submaps.mapping.ekf.compose_pose`), where ``Σ_rel`` is the
        covariance of the given relative transform. The camera's cross-covariance with the stored landmarks is
        taken as zero (the relative transform is treated as independent of the stored map).

        Args:
            state: a state returned by :meth:`close_map`, :meth:`start_new_map` or :meth:`switch_to_map`.
            T_stored_current: (4, 4) the active map frame expressed in the stored map frame.
            rel_cov: (6, 6) covariance of ``T_stored_current`` (right perturbation, ``(δθ, δp)``); zeros
                when None.

        Returns:
            The state of the map that was active before the switch.
        """
        T = np.asarray(T_stored_current, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise VisionSubmapsError("switch_to_map: T_stored_current must be a finite 4x4 transform")
        Sigma = np.zeros((6, 6)) if rel_cov is None else np.asarray(rel_cov, dtype=np.float64)
        closed = self.close_map()
        R_new, p_new, F, G = compose_pose(T[:3, :3], T[:3, 3], self.ekf.R, self.ekf.p)
        pose_cov = F @ Sigma @ F.T + G @ self.ekf.pose_cov @ G.T
        ekf = StereoEkf.from_state(state.R_map_cam, state.p_map_cam, state.landmarks_m, state.P.copy())
        ekf.set_pose(R_new, p_new, pose_cov)
        self.map_id = state.map_id
        self.T_world_map = state.T_world_map.copy()
        self._reset_map(ekf)
        self._ids = state.ids.copy()
        self._desc = state.descriptor.copy()
        self._n_found = state.n_found.copy()
        self._n_vis = state.n_visible.copy()
        self._last_found = state.last_found.copy()
        logger.info("switched to local map %d (%d landmarks)", self.map_id, len(self._ids))
        return closed

    # -- the per-frame entry point ----------------------------------------------------------------------

    def process(self, frame_index: int, timestamp_s: float, landmarks: StereoLandmarks) -> MapFrame:
        """Run prediction, association, update and map management for one frame.

        Args:
            frame_index: index of the frame in the sequence.
            timestamp_s: its time, seconds (strictly increasing).
            landmarks: the frame's stereo landmarks (rectified left pixels).

        Returns:
            The frame's map output.

        Raises:
            VisionSubmapsError: on a non-increasing timestamp or when the filter state became non-finite
                (which the recovery logic should make impossible).
        """
        with self._blas_limit():
            return self._process(frame_index, float(timestamp_s), landmarks)

    # -- checkpoints: the BLAS controller holds library handles; it is looked up again after unpickling ----

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_threadpools"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "_recheck" not in state:  # a checkpoint of an earlier version (creation poses kept separately)
            self._recheck = self.config.recheck_init_cov and not self.config.inverse_depth
            self.__dict__.pop("_init_R", None)
            self.__dict__.pop("_init_p", None)
        if ThreadpoolController is not None and self.config.blas_threads > 0:
            self._threadpools = ThreadpoolController()

    # -- internals --------------------------------------------------------------------------------------

    @contextmanager
    def _blas_limit(self) -> Iterator[None]:
        if self._threadpools is None:
            yield
            return
        with self._threadpools.limit(limits=self.config.blas_threads, user_api="blas"):
            yield

    def _reset_map(self, ekf: StereoEkf) -> None:
        self.ekf = ekf
        n = ekf.n_landmarks
        self._ids = np.zeros(n, dtype=np.int64)
        self._desc = np.zeros((n, 0), dtype=np.float32)
        self._n_found = np.zeros(n, dtype=np.int64)
        self._n_vis = np.zeros(n, dtype=np.int64)
        self._last_found = np.full(n, -1, dtype=np.int64)
        # With the re-check on: each landmark's creation pixels and whether its first re-observation is still to
        # come (the creating camera pose is the landmark's anchor in the filter, StereoEkf.anchor_R/anchor_p).
        # Landmarks of a re-anchored or re-entered map are never pending.
        self._init_z: Array | None = np.zeros((n, 3)) if self._recheck else None
        self._pending: NDArray[np.bool_] | None = np.zeros(n, dtype=bool) if self._recheck else None

    def _slots_of(self, ids: IdArray) -> NDArray[np.intp]:
        order = np.argsort(self._ids)
        pos = np.searchsorted(self._ids[order], ids)
        pos = np.clip(pos, 0, max(len(order) - 1, 0))
        if len(ids) and (len(order) == 0 or np.any(self._ids[order][pos] != ids)):
            missing = sorted(set(ids.tolist()) - set(self._ids.tolist()))
            raise VisionSubmapsError(f"landmark ids not in the active local map: {missing[:10]}")
        return order[pos].astype(np.intp)

    def _clean(self, frame_index: int, landmarks: StereoLandmarks) -> StereoLandmarks:
        z = stereo_measurements(landmarks) if len(landmarks) else np.zeros((0, 3))
        desc_ok = np.all(np.isfinite(landmarks.descriptor), axis=1) if len(landmarks) else np.zeros(0, bool)
        ok = np.all(np.isfinite(z), axis=1) & (z[:, 0] - z[:, 2] > 0) & desc_ok
        if not np.all(ok):
            logger.warning(
                "frame %d: ignoring %d landmarks with non-finite values or disparity <= 0",
                frame_index,
                int((~ok).sum()),
            )
            return landmarks.subset(ok)
        return landmarks

    def _process(self, frame_index: int, t_s: float, landmarks: StereoLandmarks) -> MapFrame:
        cfg = self.config
        t_start = time.perf_counter()
        if not np.isfinite(t_s):
            raise VisionSubmapsError(f"frame {frame_index}: non-finite timestamp")
        if self._prev_time is not None and t_s <= self._prev_time:
            raise VisionSubmapsError(
                f"frame {frame_index}: timestamp {t_s} s is not after the previous one ({self._prev_time} s)"
            )
        obs = self._clean(frame_index, landmarks)
        z_obs = stereo_measurements(obs) if len(obs) else np.zeros((0, 3))
        if self._desc.shape[1] == 0 and len(obs):
            self._desc = np.zeros((self.n_landmarks, obs.descriptor.shape[1]), dtype=np.float32)

        vo_ok = False
        recovered = False
        t_vo = t_pred = t_assoc = t_upd = 0.0
        matched_slots = np.zeros(0, dtype=np.intp)
        matched_obs = np.zeros(0, dtype=np.intp)
        candidate_obs = np.zeros(len(obs), dtype=bool)
        visible = np.zeros(0, dtype=np.intp)
        T_before = self.ekf.T_map_cam

        predicted_only = False
        gate_pose_cov: Array | None = None
        if self._started:
            dt_s = t_s - float(self._prev_time)  # type: ignore[arg-type]
            # 1. prediction
            t0 = time.perf_counter()
            vo: OdometryResult | None = None
            if self._prev_frame is not None and len(obs):
                vo = estimate_relative_pose(self._prev_frame, obs, self.camera, dt_s, self._odo_cfg)
            t_vo = time.perf_counter() - t0
            t0 = time.perf_counter()
            T_cv, Q = constant_velocity_motion(
                self._last_motion, self._last_dt, dt_s, cfg.cv_rot_sigma_rad_s, cfg.cv_trans_sigma_m_s
            )
            if vo is not None and vo.ok:
                vo_ok = True
                dR, dt = vo.T_prev_cur[:3, :3], vo.T_prev_cur[:3, 3]
                if cfg.odometry_gates_only:
                    # The odometry's information comes from the pixels of this frame and the previous one, which
                    # the update (and the map) use as well: it gives the mean of the prediction, its covariance
                    # only the association gates; the filter's prediction noise is the motion model's.
                    G = compose_pose(self.ekf.R, self.ekf.p, dR, dt)[3]
                    gate_pose_cov = G @ (vo.cov - Q) @ G.T
                    self.ekf.predict(dR, dt, Q)
                else:
                    self.ekf.predict(dR, dt, vo.cov)
            else:
                self.ekf.predict(T_cv[:3, :3], T_cv[:3, 3], Q)
                logger.debug(
                    "frame %d: constant-velocity prediction (%s)",
                    frame_index,
                    vo.reason if vo is not None else "no previous frame or no landmarks",
                )
            t_pred = time.perf_counter() - t0

            # 2. association (and 4. recovery)
            t0 = time.perf_counter()
            assoc = self._associate(obs, z_obs, weak_prior=not vo_ok, gate_pose_cov=gate_pose_cov)
            if len(assoc.slots) < cfg.recover_below_matches and self.n_landmarks >= self._odo_cfg.min_inliers:
                if self._relocalise(obs, z_obs):
                    recovered = True
                    assoc = self._associate(obs, z_obs, weak_prior=False)
                    logger.info(
                        "frame %d: relocalised in local map %d (%d associations)",
                        frame_index,
                        self.map_id,
                        len(assoc.slots),
                    )
            t_assoc = time.perf_counter() - t0

            # 3. update
            t0 = time.perf_counter()
            matched_slots, matched_obs = assoc.slots, assoc.obs
            candidate_obs, visible = assoc.candidate_obs, assoc.visible_slots
            if len(matched_slots) >= cfg.min_update_matches:
                use = np.arange(len(matched_slots))
                if 0 < cfg.max_update_obs < len(use):
                    # A seeded random subset keeps the update cost bounded without favouring any landmark.
                    rng = np.random.default_rng(frame_index)
                    use = np.sort(rng.choice(len(use), size=cfg.max_update_obs, replace=False))
                idx = (3 * use[:, None] + np.arange(3)).reshape(-1)
                PHt = assoc.PHt if len(use) == len(matched_slots) else assoc.PHt[:, idx]
                S = assoc.S if len(use) == len(matched_slots) else assoc.S[np.ix_(idx, idx)]
                try:
                    self.ekf.update(matched_slots[use], assoc.innovation[use], PHt, S)
                except VisionSubmapsError as exc:
                    logger.warning("frame %d: update skipped: %s", frame_index, exc)
                    matched_slots = matched_slots[:0]
                    matched_obs = matched_obs[:0]
            else:
                matched_slots = matched_slots[:0]
                matched_obs = matched_obs[:0]
            predicted_only = len(matched_slots) == 0
            t_upd = time.perf_counter() - t0
            if not recovered:  # a relocalisation jump is not a velocity
                self._last_motion = se3_inverse(T_before) @ self.ekf.T_map_cam
                self._last_dt = dt_s

        # 5. map management
        t0 = time.perf_counter()
        matched_ids = self._ids[matched_slots].copy()
        self._n_vis[visible] += 1
        self._n_found[matched_slots] += 1
        self._last_found[matched_slots] = frame_index
        if len(matched_slots):
            self._desc[matched_slots] = obs.descriptor[matched_obs]
            if cfg.cartesian_linearity_index > 0:
                lin = self.ekf.linearity_index(matched_slots)
                self.ekf.to_cartesian(matched_slots[lin < cfg.cartesian_linearity_index])
        matched_now = np.zeros(self.n_landmarks, dtype=bool)
        matched_now[matched_slots] = True
        ratio = self._n_found / np.maximum(self._n_vis, 1)
        failing = (
            (self._n_vis >= cfg.removal_min_visible) & (ratio < cfg.removal_min_found_ratio) & ~matched_now
        ) | self.ekf.beyond_infinity()
        new_ids, new_obs = self._initialise(frame_index, obs, z_obs, matched_obs, candidate_obs)
        failing = np.concatenate([failing, np.zeros(len(new_ids), dtype=bool)])
        # One removal per frame (each costs a copy of P): the failing landmarks and, above the cap, the weakest.
        removed_ids = self._remove(np.flatnonzero(failing | self._weakest(frame_index, failing)))
        t_manage = time.perf_counter() - t0

        if not self.ekf.is_finite():
            raise VisionSubmapsError(f"frame {frame_index}: the filter state became non-finite")
        self._started = True
        self._prev_frame = obs
        self._prev_time = t_s
        self._last_frame_index = frame_index
        T_map_cam = self.ekf.T_map_cam
        total = time.perf_counter() - t_start
        return MapFrame(
            frame_index=int(frame_index),
            timestamp_s=t_s,
            map_id=self.map_id,
            T_map_cam=T_map_cam,
            pose_cov=self.ekf.pose_cov,
            T_world_cam=self.T_world_map @ T_map_cam,
            matched_ids=matched_ids.astype(np.int64),
            matched_obs_index=matched_obs.astype(np.int64),
            new_ids=new_ids,
            new_obs_index=new_obs.astype(np.int64),
            removed_ids=removed_ids.astype(np.int64),
            n_landmarks=self.n_landmarks,
            n_matched=int(len(matched_ids)),
            n_visible=int(len(visible)),
            vo_ok=vo_ok,
            predicted_only=predicted_only,
            recovered=recovered,
            times=FrameTimes(
                odometry_ms=1e3 * t_vo,
                predict_ms=1e3 * t_pred,
                associate_ms=1e3 * t_assoc,
                update_ms=1e3 * t_upd,
                manage_ms=1e3 * t_manage,
                total_ms=1e3 * total,
            ),
        )

    def _associate(
        self, obs: StereoLandmarks, z_obs: Array, weak_prior: bool, gate_pose_cov: Array | None = None
    ) -> _Association:
        """Individual gating, descriptor choice (mutual best + ratio), RANSAC and joint-compatibility checks.

        ``weak_prior`` (the prediction came from constant velocity) forces the RANSAC check: wide gates let
        look-alike regions through, and a wrong pair among few is jointly compatible with a wrong pose.
        ``gate_pose_cov`` (6, 6), when given, is added to the pose covariance in the gates only (the
        innovation covariances of the individual and joint tests), not in the returned ``S`` of the update.
        """
        cfg = self.config
        n, k = self.n_landmarks, len(obs)
        empty = np.zeros(0, dtype=np.intp)
        if n == 0:
            return _Association(
                empty, empty, np.zeros(k, bool), empty, np.zeros((0, 3)), np.zeros((0, 0)), np.zeros((0, 0))
            )
        z_hat, H_pose, H_point, c = self.ekf.observe(self.camera, np.arange(n))
        cam = self.camera
        m = cfg.image_margin_px
        vis = (
            (c[:, 2] > cfg.min_depth_m)
            & (z_hat[:, 0] >= m)
            & (z_hat[:, 0] <= cam.width_px - 1 - m)
            & (z_hat[:, 1] >= m)
            & (z_hat[:, 1] <= cam.height_px - 1 - m)
            & (z_hat[:, 2] >= -m)
        )
        vslots = np.flatnonzero(vis).astype(np.intp)
        z_hat, H_pose, H_point = z_hat[vslots], H_pose[vslots], H_point[vslots]
        if len(vslots) == 0 or k == 0:
            return _Association(
                empty, empty, np.zeros(k, bool), vslots, np.zeros((0, 3)), np.zeros((0, 0)), np.zeros((0, 0))
            )
        S = self.ekf.innovation_cov_blocks(vslots, H_pose, H_point, self._meas_cov)
        if gate_pose_cov is not None:
            S = S + H_pose @ gate_pose_cov @ H_pose.transpose(0, 2, 1)
        S_inv = np.linalg.inv(S)
        nu = z_obs[None, :, :] - z_hat[:, None, :]  # (v, k, 3)
        d2 = np.einsum("vki,vij,vkj->vk", nu, S_inv, nu)
        sim = self._desc[vslots].astype(np.float64) @ obs.descriptor.astype(np.float64).T
        ddesc = np.sqrt(np.clip(2.0 - 2.0 * sim, 0.0, None))
        cand = (d2 < self._gate) & (ddesc <= cfg.max_descriptor_dist)
        candidate_obs = cand.any(axis=0)
        cost = np.where(cand, ddesc, np.inf)
        best_obs = np.argmin(cost, axis=1)
        best_lm = np.argmin(cost, axis=0)
        rows = np.flatnonzero(np.isfinite(cost[np.arange(len(vslots)), best_obs]))
        rows = rows[best_lm[best_obs[rows]] == rows]
        cols = best_obs[rows]
        if cfg.ratio_test < 1.0 and len(rows):
            d1 = cost[rows, cols]
            c_row = cost[rows].copy()
            c_row[np.arange(len(rows)), cols] = np.inf
            c_col = cost[:, cols].copy()
            c_col[rows, np.arange(len(rows))] = np.inf
            second = np.minimum(c_row.min(axis=1), c_col.min(axis=0))
            ok = d1 < cfg.ratio_test * second
            rows, cols = rows[ok], cols[ok]
        if len(rows) >= 4 and (weak_prior or len(rows) < cfg.ransac_check_below):
            rows, cols = self._ransac_check(vslots, rows, cols, z_obs)
        self._recheck_initial_cov(vslots[rows], z_obs[cols])
        rows, cols, PHt, S_joint = self._joint_compatibility(
            vslots, rows, cols, z_obs, z_hat, H_pose, H_point, gate_pose_cov
        )
        nu_joint = z_obs[cols] - z_hat[rows]
        return _Association(vslots[rows], cols.astype(np.intp), candidate_obs, vslots, nu_joint, PHt, S_joint)

    def _recheck_initial_cov(self, slots: NDArray[np.intp], z_new: Array) -> None:
        """At a landmark's first re-observation, re-evaluate its initial pixel covariance at an independent depth.

        Only for Cartesian landmarks (``MapperConfig.inverse_depth`` False); an anchored inverse-depth
        landmark's initial pixel covariance is exact and needs no re-check.

        A new landmark's covariance ``J_z(z) σ² J_z(z)^T`` is evaluated at its own noisy disparity ``d``: the
        depth variance scales as ``1/d⁴``, so a landmark whose disparity noise made it look closer is also
        given a covariance too small by ``≈ 4 δd / d`` — its weight is correlated with its error, and every
        such landmark pulls the camera the same way (a bias that does not average out; at 0.5 px noise and
        10 px disparity the weight is off by ±30 %). The first re-observation ``z_new`` (independent noise)
        triangulated from the predicted pose and moved into the creating camera gives an independent disparity
        ``d'``; the pixel term re-evaluated there replaces the original where it is larger (only the positive
        part of the difference is added, so ``P`` stays positive semi-definite and only the overconfident
        direction of the correlation is corrected). ``d'`` is limited to ``[max(d/2, d - 6σ), d]``.

        Args:
            slots: (k,) landmarks about to be associated.
            z_new: (k, 3) their observations in this frame, pixels.
        """
        pending, init_z = self._pending, self._init_z
        if pending is None or init_z is None:
            return
        pend = pending[slots]
        if not np.any(pend):
            return
        slots, z_new = slots[pend], z_new[pend]
        pending[slots] = False
        cam, sigma = self.camera, self.config.pixel_sigma_px
        c_new, _ = triangulate_stereo(cam, z_new)
        m_alt = c_new @ self.ekf.R.T + self.ekf.p
        R_i, p_i, z_i = self.ekf.anchor_R[slots], self.ekf.anchor_p[slots], init_z[slots]
        depth_alt = np.einsum("kj,kj->k", R_i[:, :, 2], m_alt - p_i)  # third row of R_i^T (m - p_i)
        d_init = z_i[:, 0] - z_i[:, 2]
        d_alt = cam.focal_px * cam.baseline_m / np.maximum(depth_alt, 1e-9)
        d_alt = np.clip(d_alt, np.maximum(0.5 * d_init, d_init - 6.0 * sigma), d_init)
        z_alt = z_i.copy()
        z_alt[:, 2] = z_i[:, 0] - d_alt
        _, J0 = triangulate_stereo(cam, z_i)
        _, J1 = triangulate_stereo(cam, z_alt)
        diff = sigma**2 * (J1 @ J1.transpose(0, 2, 1) - J0 @ J0.transpose(0, 2, 1))  # creating-camera frame
        w, V = np.linalg.eigh(0.5 * (diff + diff.transpose(0, 2, 1)))
        extra_cam = np.einsum("kij,kj,klj->kil", V, np.maximum(w, 0.0), V)
        self.ekf.inflate_landmarks(slots, R_i @ extra_cam @ R_i.transpose(0, 2, 1))

    def _ransac_check(
        self, vslots: NDArray[np.intp], rows: NDArray[np.intp], cols: NDArray[np.intp], z_obs: Array
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Keep the pairs consistent with one camera pose (P3P RANSAC on map points ↔ left pixels)."""
        pose = ransac_pnp(self.ekf.points(vslots[rows])[0], z_obs[cols, :2], self.camera, self._odo_cfg)
        if pose is None:
            return rows, cols  # nothing to verify against: the joint-compatibility test decides
        inliers = pose[2]
        if inliers.sum() < 4:
            return rows, cols
        return rows[inliers], cols[inliers]

    def _joint_compatibility(
        self,
        vslots: NDArray[np.intp],
        rows: NDArray[np.intp],
        cols: NDArray[np.intp],
        z_obs: Array,
        z_hat: Array,
        H_pose: Array,
        H_point: Array,
        gate_pose_cov: Array | None = None,
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], Array, Array]:
        """Drop pairs until the batch's joint NIS passes χ²(3k): always the worst leave-one-out pair.

        ``gate_pose_cov`` (6, 6), when given, is added to the pose covariance of the test (see
        :meth:`_associate`); the returned ``S`` is the filter's.

        Returns:
            The kept ``rows`` (into the visible landmarks) and ``cols`` (into the observations), and the
            batch's ``P H^T`` (N, 3k) and ``S`` (3k, 3k) restricted to them (reused by the update).
        """
        PHt, S = self.ekf.joint_terms(vslots[rows], H_pose[rows], H_point[rows], self._meas_cov)
        if len(rows) < 2:
            return rows, cols, PHt, S
        nu = (z_obs[cols] - z_hat[rows]).reshape(-1)
        S_test = S
        if gate_pose_cov is not None:
            Hp = H_pose[rows].reshape(-1, 6)
            S_test = S + Hp @ gate_pose_cov @ Hp.T
        keep = np.arange(len(rows))
        while len(keep) >= 2:
            idx = (3 * keep[:, None] + np.arange(3)).reshape(-1)
            S_k = S_test[np.ix_(idx, idx)]
            nu_k = nu[idx]
            try:
                S_inv = np.linalg.inv(S_k)
            except np.linalg.LinAlgError:
                break
            y = S_inv @ nu_k
            if float(nu_k @ y) <= chi2.ppf(self.config.joint_probability, len(idx)):
                break
            # Conditional Mahalanobis distance of each pair given all the others: y_i^T (S^-1)_ii^-1 y_i.
            Yb = y.reshape(-1, 3)
            blocks = np.stack([S_inv[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(len(keep))])
            cond = np.einsum("ki,kij,kj->k", Yb, np.linalg.inv(blocks), Yb)
            keep = np.delete(keep, int(np.argmax(cond)))
        if len(keep) < len(rows):
            idx = (3 * keep[:, None] + np.arange(3)).reshape(-1)
            PHt, S = PHt[:, idx], S[np.ix_(idx, idx)]
        return rows[keep], cols[keep], PHt, S

    def _relocalise(self, obs: StereoLandmarks, z_obs: Array) -> bool:
        """Register the frame against all landmarks of the map; on success reset the pose (cross-cov 0)."""
        n = self.n_landmarks
        if n == 0 or len(obs) == 0:
            return False
        ocfg = self._odo_cfg
        a, b, _ = match_descriptors(
            self._desc, obs.descriptor, self.config.max_descriptor_dist, ocfg.ratio_test
        )
        if len(a) < ocfg.min_matches:
            return False
        points, cov = self.ekf.landmark_estimates(a.astype(np.intp))
        reg = register_to_points(points, cov, z_obs[b], self.camera, ocfg)
        if not reg.ok:
            logger.debug("relocalisation failed: %s", reg.reason)
            return False
        self.ekf.set_pose(reg.T_prev_cur[:3, :3], reg.T_prev_cur[:3, 3], reg.cov)
        return True

    def _remove(self, slots: NDArray[np.intp]) -> IdArray:
        if len(slots) == 0:
            return np.zeros(0, dtype=np.int64)
        removed = self._ids[slots].copy()
        self.ekf.remove(slots)
        keep = np.ones(len(self._ids), dtype=bool)
        keep[slots] = False
        self._ids, self._desc = self._ids[keep], self._desc[keep]
        self._n_found, self._n_vis, self._last_found = (
            self._n_found[keep],
            self._n_vis[keep],
            self._last_found[keep],
        )
        if self._init_z is not None and self._pending is not None:
            self._init_z, self._pending = self._init_z[keep], self._pending[keep]
        return removed

    def _initialise(
        self,
        frame_index: int,
        obs: StereoLandmarks,
        z_obs: Array,
        matched_obs: NDArray[np.intp],
        candidate_obs: NDArray[np.bool_],
    ) -> tuple[IdArray, NDArray[np.intp]]:
        cfg = self.config
        free = np.ones(len(obs), dtype=bool)
        free[matched_obs] = False
        free &= ~candidate_obs  # ambiguous with an existing landmark: neither matched nor new
        free &= (z_obs[:, 0] - z_obs[:, 2]) >= cfg.min_init_parallax_rad * self.camera.focal_px
        idx = np.flatnonzero(free)
        idx = idx[np.argsort(-obs.quality[idx], kind="stable")][: cfg.max_new_per_frame]
        if len(idx) == 0:
            return np.zeros(0, dtype=np.int64), idx
        self.ekf.augment(self.camera, z_obs[idx], self._meas_cov, inverse_depth=cfg.inverse_depth)
        ids = np.arange(self._next_id, self._next_id + len(idx), dtype=np.int64)
        self._next_id += len(idx)
        self._ids = np.concatenate([self._ids, ids])
        self._desc = np.vstack([self._desc, obs.descriptor[idx].astype(np.float32)])
        self._n_found = np.concatenate([self._n_found, np.zeros(len(idx), dtype=np.int64)])
        self._n_vis = np.concatenate([self._n_vis, np.zeros(len(idx), dtype=np.int64)])
        self._last_found = np.concatenate([self._last_found, np.full(len(idx), frame_index, dtype=np.int64)])
        if self._init_z is not None and self._pending is not None:
            self._init_z = np.concatenate([self._init_z, z_obs[idx]])
            self._pending = np.concatenate([self._pending, np.ones(len(idx), dtype=bool)])
        return ids, idx

    def _weakest(self, frame_index: int, failing: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Mask of the landmarks to prune so that at most ``max_landmarks`` survive the removal of ``failing``."""
        out = np.zeros(self.n_landmarks, dtype=bool)
        excess = int(self.n_landmarks - failing.sum()) - self.config.max_landmarks
        if excess <= 0:
            return out
        seen_now = self._last_found == frame_index  # associated or created in this frame
        ratio = self._n_found / np.maximum(self._n_vis, 1)
        # lexsort: the last key is the primary one. Weakest first: not seen now, low ratio, few detections.
        order = np.lexsort((self._n_found, ratio, seen_now))
        order = order[~failing[order]]
        out[order[:excess]] = True
        return out
