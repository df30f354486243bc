"""Records the map stage hands out: per-frame output, landmark estimates, the stored state of a local map.

Frozen dataclasses of numpy arrays (:class:`MapFrame`, :class:`FrameTimes`, :class:`MapLandmarks`,
:class:`LocalMapState`); :class:`vision_submaps.mapping.mapper.LocalMapper` fills them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IdArray = NDArray[np.int64]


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
        vo_keypoints: that odometry came from the corner keypoints rather than the region landmarks.
        vo_compass: the turn between the frames' thumbnails (:mod:`vision_submaps.mapping.compass`) guided the
            odometry's matching, or (with ``vo_ok`` False) gave the prediction itself.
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
    vo_keypoints: bool = False
    vo_compass: bool = False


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
