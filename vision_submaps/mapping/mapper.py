"""The map stage: an EKF-SLAM local map fed by stereo region landmarks (paper Sec. III-A).

Per frame (:meth:`LocalMapper.process`):

1. **Prediction** from visual odometry against the previous frame (:mod:`vision_submaps.mapping.prediction`:
   region landmarks, corner keypoints, or the thumbnails' turn): its mean gives the predicted pose and its
   covariance the association gates; the filter's prediction noise is the motion model's
   ``diag(σ_ω² Δt², σ_v² Δt²)`` (``odometry_gates_only``: the region odometry's pixels enter the update too;
   docs/ekf.md). When it fails, the constant-velocity prediction is used instead (``vo_ok`` False).
2. **Data association** (:mod:`vision_submaps.mapping.association`): χ²(3) gates on the stereo innovation,
   descriptor choice (mutual best + ratio test), a P3P RANSAC check and joint compatibility (χ²(3k)). This is
   the batch data association whose output drives the covisibility graph.
3. **Update**: one batched EKF update with the associated observations (at most ``max_update_obs``).
4. **Recovery**: when almost nothing was associated, the frame is registered against the whole local map by
   descriptor matching + P3P RANSAC; on success the camera pose is reset (``recovered`` True) and the
   association is run again.
5. **Map management** (:mod:`vision_submaps.mapping.landmarks`): unambiguous unassociated observations with
   enough stereo parallax become new landmarks with full cross-covariance; landmarks rarely found where they
   were predicted visible are removed, and the weakest go above ``max_landmarks``.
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
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import VisionSubmapsError
from vision_submaps.core.geometry import se3_inverse
from vision_submaps.core.types import StereoKeypoints, StereoLandmarks, Thumbnail

from .association import (
    Association,
    chi2_quantile,
    individual_pairs,
    joint_compatibility,
    predict_visible,
    ransac_check,
    register_to_map,
)
from .config import MapperConfig
from .ekf import StereoEkf
from .landmarks import LandmarkBookkeeping
from .observation import compose_pose
from .odometry import OdometryResult, constant_velocity_motion, stereo_measurements
from .prediction import PreviousFrame, frame_odometry
from .records import FrameTimes, LocalMapState, MapFrame, MapLandmarks

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]
IdArray = NDArray[np.int64]

try:  # optional: small dense algebra is several times faster with one BLAS thread
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl ships with scikit-learn
    ThreadpoolController = None


@dataclass(frozen=True)
class _Tracked:
    """What prediction, association and update gave for one frame (nothing on the first frame)."""

    matched_slots: NDArray[np.intp]  # (k,) slots of the landmarks used in the update
    matched_obs: NDArray[np.intp]  # (k,) their observation indices
    candidate_obs: NDArray[np.bool_]  # (n_obs,) gated & descriptor-close to some landmark
    visible: NDArray[np.intp]  # landmarks predicted visible
    vo_ok: bool = False  # visual odometry gave the prediction
    vo_keypoints: bool = False  # ... from the corner keypoints
    vo_compass: bool = False  # the thumbnails' turn guided the matching or gave the prediction
    recovered: bool = False  # the pose was reset by relocalisation
    predicted_only: bool = False  # no update was made
    t_vo: float = 0.0  # seconds of the odometry, prediction, association and update
    t_pred: float = 0.0
    t_assoc: float = 0.0
    t_upd: float = 0.0


class LocalMapper(LandmarkBookkeeping):
    """EKF-SLAM local mapping of stereo region landmarks.

    The landmark bookkeeping (counters, creation, removal, pruning) is inherited from
    :class:`vision_submaps.mapping.landmarks.LandmarkBookkeeping`; the association steps are the functions of
    :mod:`vision_submaps.mapping.association`.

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
        self._gate = chi2_quantile(self.config.gate_probability, 3)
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
        self._prev_keypoints: StereoKeypoints | None = None
        self._prev_thumbnail: Thumbnail | None = None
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
        ``F Σ_rel F^T + G P_cam G^T`` (:func:`vision_submaps.mapping.observation.compose_pose`), where ``Σ_rel`` is the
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

    def process(
        self,
        frame_index: int,
        timestamp_s: float,
        landmarks: StereoLandmarks,
        keypoints: StereoKeypoints | None = None,
        thumbnail: Thumbnail | None = None,
    ) -> MapFrame:
        """Run prediction, association, update and map management for one frame.

        Args:
            frame_index: index of the frame in the sequence.
            timestamp_s: its time, seconds (strictly increasing).
            landmarks: the frame's stereo landmarks (rectified left pixels).
            keypoints: the frame's stereo corner keypoints, when the front end gave them, and
            thumbnail: a small copy of its left image: the odometry's further evidence
                (:mod:`vision_submaps.mapping.prediction`).

        Returns:
            The frame's map output.

        Raises:
            VisionSubmapsError: on a non-increasing timestamp or when the filter state became non-finite
                (which the recovery logic should make impossible).
        """
        with self._blas_limit():
            return self._process(frame_index, float(timestamp_s), landmarks, keypoints, thumbnail)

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

    # -- the per-frame steps ----------------------------------------------------------------------------

    def _process(
        self,
        frame_index: int,
        t_s: float,
        landmarks: StereoLandmarks,
        keypoints: StereoKeypoints | None,
        thumbnail: Thumbnail | None,
    ) -> MapFrame:
        t_start = time.perf_counter()
        self._check_timestamp(frame_index, t_s)
        obs = self._clean(frame_index, landmarks)
        z_obs = stereo_measurements(obs) if len(obs) else np.zeros((0, 3))
        if self._desc.shape[1] == 0 and len(obs):
            self._desc = np.zeros((self.n_landmarks, obs.descriptor.shape[1]), dtype=np.float32)
        if self._started:
            track = self._track(frame_index, t_s, obs, z_obs, keypoints, thumbnail)
        else:
            empty = np.zeros(0, dtype=np.intp)
            track = _Tracked(empty, empty, np.zeros(len(obs), dtype=bool), empty)

        # 5. map management
        t0 = time.perf_counter()
        matched_ids, new_ids, new_obs, removed_ids = self._manage(
            frame_index,
            obs,
            z_obs,
            track.matched_slots,
            track.matched_obs,
            track.candidate_obs,
            track.visible,
        )
        t_manage = time.perf_counter() - t0

        if not self.ekf.is_finite():
            raise VisionSubmapsError(f"frame {frame_index}: the filter state became non-finite")
        self._started = True
        self._prev_frame = obs
        self._prev_keypoints = keypoints
        self._prev_thumbnail = thumbnail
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
            matched_obs_index=track.matched_obs.astype(np.int64),
            new_ids=new_ids,
            new_obs_index=new_obs.astype(np.int64),
            removed_ids=removed_ids.astype(np.int64),
            n_landmarks=self.n_landmarks,
            n_matched=int(len(matched_ids)),
            n_visible=int(len(track.visible)),
            vo_ok=track.vo_ok,
            vo_keypoints=track.vo_keypoints,
            vo_compass=track.vo_compass,
            predicted_only=track.predicted_only,
            recovered=track.recovered,
            times=FrameTimes(
                odometry_ms=1e3 * track.t_vo,
                predict_ms=1e3 * track.t_pred,
                associate_ms=1e3 * track.t_assoc,
                update_ms=1e3 * track.t_upd,
                manage_ms=1e3 * t_manage,
                total_ms=1e3 * total,
            ),
        )

    def _check_timestamp(self, frame_index: int, t_s: float) -> None:
        if not np.isfinite(t_s):
            raise VisionSubmapsError(f"frame {frame_index}: non-finite timestamp")
        if self._prev_time is not None and t_s <= self._prev_time:
            raise VisionSubmapsError(
                f"frame {frame_index}: timestamp {t_s} s is not after the previous one ({self._prev_time} s)"
            )

    def _track(
        self,
        frame_index: int,
        t_s: float,
        obs: StereoLandmarks,
        z_obs: Array,
        keypoints: StereoKeypoints | None,
        thumbnail: Thumbnail | None = None,
    ) -> _Tracked:
        """Steps 1-4 of a frame after the first: prediction, association (with recovery) and update."""
        T_before = self.ekf.T_map_cam
        dt_s = t_s - float(self._prev_time)  # type: ignore[arg-type]
        # 1. prediction
        t0 = time.perf_counter()
        prev = PreviousFrame(
            self._prev_frame,
            getattr(self, "_prev_keypoints", None),  # None in a checkpoint of an older version
            getattr(self, "_prev_thumbnail", None),
            self._last_motion,
            self._last_dt,
        )
        cv_sigmas = (self.config.cv_rot_sigma_rad_s, self.config.cv_trans_sigma_m_s)
        odo = frame_odometry(prev, obs, keypoints, thumbnail, self.camera, dt_s, self._odo_cfg, cv_sigmas)
        t_vo = time.perf_counter() - t0
        t0 = time.perf_counter()
        vo_ok, gate_pose_cov = self._predict(frame_index, dt_s, odo.vo, odo.independent)
        vo_ok = vo_ok and not odo.turn_only  # the turn alone: the association's weak-prior checks apply
        t_pred = time.perf_counter() - t0

        # 2. association (and 4. recovery)
        t0 = time.perf_counter()
        assoc, recovered = self._associate_or_recover(frame_index, obs, z_obs, vo_ok, gate_pose_cov)
        t_assoc = time.perf_counter() - t0

        # 3. update
        t0 = time.perf_counter()
        matched_slots, matched_obs = self._update(frame_index, assoc)
        predicted_only = len(matched_slots) == 0
        t_upd = time.perf_counter() - t0
        if not recovered:  # a relocalisation jump is not a velocity
            self._last_motion = se3_inverse(T_before) @ self.ekf.T_map_cam
            self._last_dt = dt_s
        return _Tracked(
            matched_slots,
            matched_obs,
            assoc.candidate_obs,
            assoc.visible_slots,
            vo_ok=vo_ok,
            vo_keypoints=odo.keypoints and vo_ok,
            vo_compass=odo.turn,
            recovered=recovered,
            predicted_only=predicted_only,
            t_vo=t_vo,
            t_pred=t_pred,
            t_assoc=t_assoc,
            t_upd=t_upd,
        )

    def _predict(
        self, frame_index: int, dt_s: float, vo: OdometryResult | None, independent: bool = False
    ) -> tuple[bool, Array | None]:
        """EKF prediction by the odometry, or by constant velocity when it failed.

        An odometry of the region landmarks shares its pixels with the update (``odometry_gates_only``: its mean
        only); one of the corner keypoints or of the thumbnails' turn (``independent``) does not, as neither
        enters the update, so its covariance is the prediction noise.

        Returns:
            Whether the odometry gave the prediction, and the extra pose covariance of the association gates
            (``odometry_gates_only``; None otherwise).
        """
        cfg = self.config
        T_cv, Q = constant_velocity_motion(
            self._last_motion, self._last_dt, dt_s, cfg.cv_rot_sigma_rad_s, cfg.cv_trans_sigma_m_s
        )
        if vo is not None and vo.ok:
            dR, dt = vo.T_prev_cur[:3, :3], vo.T_prev_cur[:3, 3]
            if cfg.odometry_gates_only and not independent:
                # The odometry's information comes from the pixels of this frame and the previous one, which
                # the update (and the map) use as well: it gives the mean of the prediction, its covariance
                # only the association gates; the filter's prediction noise is the motion model's.
                G = compose_pose(self.ekf.R, self.ekf.p, dR, dt)[3]
                gate_pose_cov = G @ (vo.cov - Q) @ G.T
                self.ekf.predict(dR, dt, Q)
                return True, gate_pose_cov
            self.ekf.predict(dR, dt, vo.cov)
            return True, None
        self.ekf.predict(T_cv[:3, :3], T_cv[:3, 3], Q)
        why = vo.reason if vo is not None else "no previous frame or no landmarks"
        logger.debug("frame %d: constant-velocity prediction (%s)", frame_index, why)
        return False, None

    def _associate_or_recover(
        self, frame_index: int, obs: StereoLandmarks, z_obs: Array, vo_ok: bool, gate_pose_cov: Array | None
    ) -> tuple[Association, bool]:
        """Association; with too few pairs, relocalisation and association again (True when relocalised)."""
        assoc = self._associate(obs, z_obs, weak_prior=not vo_ok, gate_pose_cov=gate_pose_cov)
        if (
            len(assoc.slots) < self.config.recover_below_matches
            and self.n_landmarks >= self._odo_cfg.min_inliers
        ):
            if self._relocalise(obs, z_obs):
                assoc = self._associate(obs, z_obs, weak_prior=False)
                n = len(assoc.slots)
                logger.info(
                    "frame %d: relocalised in local map %d (%d associations)", frame_index, self.map_id, n
                )
                return assoc, True
        return assoc, False

    def _update(self, frame_index: int, assoc: Association) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """The batched EKF update; returns the associations it used (none when it was skipped)."""
        cfg = self.config
        matched_slots, matched_obs = assoc.slots, assoc.obs
        if len(matched_slots) < cfg.min_update_matches:
            return matched_slots[:0], matched_obs[:0]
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
            return matched_slots[:0], matched_obs[:0]
        return matched_slots, matched_obs

    def _associate(
        self, obs: StereoLandmarks, z_obs: Array, weak_prior: bool, gate_pose_cov: Array | None = None
    ) -> Association:
        """Individual gating, descriptor choice (mutual best + ratio), RANSAC and joint-compatibility checks.

        ``weak_prior`` (the prediction came from constant velocity) forces the RANSAC check: wide gates let
        look-alike regions through, and a wrong pair among few is jointly compatible with a wrong pose.
        ``gate_pose_cov`` (6, 6), when given, is added to the pose covariance in the gates only (the
        innovation covariances of the individual and joint tests), not in the returned ``S`` of the update.
        """
        cfg = self.config
        if self.n_landmarks == 0:
            return Association.empty(len(obs), np.zeros(0, dtype=np.intp))
        pred = predict_visible(self.ekf, self.camera, cfg)
        vslots = pred.slots
        if len(vslots) == 0 or len(obs) == 0:
            return Association.empty(len(obs), vslots)
        candidate_obs, rows, cols = individual_pairs(
            self.ekf, pred, z_obs, self._desc, obs, self._meas_cov, self._gate, cfg, gate_pose_cov
        )
        if len(rows) >= 4 and (weak_prior or len(rows) < cfg.ransac_check_below):
            rows, cols = ransac_check(self.ekf, self.camera, self._odo_cfg, vslots, rows, cols, z_obs)
        self._recheck_initial_cov(vslots[rows], z_obs[cols])
        rows, cols, PHt, S_joint = joint_compatibility(
            self.ekf, pred, rows, cols, z_obs, self._meas_cov, cfg.joint_probability, gate_pose_cov
        )
        nu_joint = z_obs[cols] - pred.z_hat[rows]
        return Association(vslots[rows], cols.astype(np.intp), candidate_obs, vslots, nu_joint, PHt, S_joint)

    def _relocalise(self, obs: StereoLandmarks, z_obs: Array) -> bool:
        """Register the frame against all landmarks of the map; on success reset the pose (cross-cov 0)."""
        reg = register_to_map(
            self.ekf, self.camera, self._desc, obs, z_obs, self.config.max_descriptor_dist, self._odo_cfg
        )
        if reg is None:
            return False
        if not reg.ok:
            logger.debug("relocalisation failed: %s", reg.reason)
            return False
        self.ekf.set_pose(reg.T_prev_cur[:3, :3], reg.T_prev_cur[:3, 3], reg.cov)
        return True
