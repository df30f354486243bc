"""Which odometry predicts a frame: the region landmarks, the corner keypoints, or the thumbnails' turn.

:func:`frame_odometry` is the map stage's step 1 (:mod:`vision_submaps.mapping.mapper`):

1. the region odometry (:func:`~vision_submaps.mapping.odometry.estimate_relative_pose`);
2. where it fails or keeps fewer than ``keypoint_below_inliers`` inliers and the front end gave corner
   keypoints, the keypoint odometry; the estimate with more inliers stands;
3. where both fail, the turn between the two frames' thumbnails (:mod:`vision_submaps.mapping.compass`)
   guides the matching to where it predicts each landmark and corner (:func:`estimate_relative_pose_guided`);
   when that registration fails too, the turn itself gives the prediction, but only where it refutes constant
   velocity (outside the χ²(3) 99 % bound of the motion model's rotation noise). Within that bound constant
   velocity stands: the thumbnails of a near wall read 0.5-1° per frame off, biased by the parallax of the
   translation (worldgen's V2), while a turn that accelerates (36° then 56° in two frames on V6's U-turn) is
   what constant velocity cannot follow.

The keypoints' and the turn's estimates are evidence the EKF update does not use again (``independent``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.geometry import se3, so3_log
from vision_submaps.core.types import StereoKeypoints, StereoLandmarks, Thumbnail

from .compass import align_rotation
from .observation import observe, triangulate_stereo
from .odometry import (
    CHI2_3_99,
    OdometryConfig,
    OdometryResult,
    constant_velocity_motion,
    estimate_relative_pose,
    estimate_relative_pose_keypoints,
    register_matches,
    stereo_measurements,
    usable_stereo,
)

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FrameOdometry:
    """The prediction's odometry of one frame.

    Attributes:
        vo: the estimate (None: none was tried, e.g. no previous frame); ``vo.ok`` False: constant velocity.
        keypoints: it came from the corner keypoints.
        turn: the thumbnails' turn guided it, or (``vo.n_inliers`` 0) is it.
    """

    vo: OdometryResult | None
    keypoints: bool = False
    turn: bool = False

    @property
    def independent(self) -> bool:
        """Its pixels do not enter the EKF update (keypoints, thumbnails): its covariance is prediction noise."""
        return self.keypoints or self.turn

    @property
    def turn_only(self) -> bool:
        """The turn alone, no registration: the association keeps its weak-prior checks."""
        return self.turn and self.vo is not None and self.vo.n_inliers == 0


@dataclass(frozen=True)
class PreviousFrame:
    """What the odometry keeps of the previous frame."""

    landmarks: StereoLandmarks | None
    keypoints: StereoKeypoints | None
    thumbnail: Thumbnail | None
    motion: Array  # (4, 4) T_prev_cur of the last frame step (posterior), for constant velocity
    dt_s: float  # its duration, seconds


def frame_odometry(
    prev: PreviousFrame,
    obs: StereoLandmarks,
    keypoints: StereoKeypoints | None,
    thumbnail: Thumbnail | None,
    camera: StereoCamera,
    dt_s: float,
    cfg: OdometryConfig,
    cv_sigmas: tuple[float, float],
) -> FrameOdometry:
    """The odometry that predicts the current frame (see the module docstring).

    Args:
        prev: the previous frame's landmarks, keypoints, thumbnail and last motion.
        obs: the current frame's landmarks.
        keypoints: its corner keypoints, or None.
        thumbnail: its thumbnail, or None.
        camera: the rectified rig.
        dt_s: time since the previous frame, seconds.
        cfg: the odometry settings.
        cv_sigmas: the constant-velocity model's ``(σ_ω rad/s, σ_v m/s)``.
    """
    vo: OdometryResult | None = None
    if prev.landmarks is not None and len(obs):
        vo = estimate_relative_pose(prev.landmarks, obs, camera, dt_s, cfg)
    from_kp = False
    if (
        keypoints is not None
        and prev.keypoints is not None
        and (vo is None or not vo.ok or vo.n_inliers < cfg.keypoint_below_inliers)
    ):
        vo_kp = estimate_relative_pose_keypoints(prev.keypoints, keypoints, camera, dt_s, cfg)
        if vo_kp.ok and (vo is None or not vo.ok or vo_kp.n_inliers > vo.n_inliers):
            vo, from_kp = vo_kp, True
    if (vo is not None and vo.ok) or not cfg.compass or thumbnail is None or prev.thumbnail is None:
        return FrameOdometry(vo, from_kp)
    turn = align_rotation(prev.thumbnail, thumbnail, camera, min_ncc=cfg.compass_min_ncc)
    if not turn.ok:
        logger.debug("no turn from the thumbnails (%s)", turn.reason)
        return FrameOdometry(vo)
    if prev.landmarks is not None:
        guided, from_kp = estimate_relative_pose_guided(
            prev.landmarks, obs, prev.keypoints, keypoints, turn.R_cur_prev, camera, dt_s, cfg
        )
        if guided.ok:
            return FrameOdometry(guided, from_kp, turn=True)
    T_cv, Q = constant_velocity_motion(prev.motion, prev.dt_s, dt_s, *cv_sigmas)
    miss = float(np.linalg.norm(so3_log(T_cv[:3, :3].T @ turn.R_cur_prev.T)))
    if miss**2 < CHI2_3_99 * float(Q[0, 0]):
        logger.debug("the thumbnails' turn agrees with constant velocity (%.1f°)", math.degrees(miss))
        return FrameOdometry(vo)
    cov = Q.copy()
    cov[:3, :3] = cfg.compass_sigma_rad**2 * np.eye(3)
    T = se3(turn.R_cur_prev.T, T_cv[:3, 3])
    logger.debug(
        "prediction by the thumbnails' turn (NCC %.2f, %.1f° from constant velocity)",
        turn.ncc,
        math.degrees(miss),
    )
    return FrameOdometry(OdometryResult(ok=True, T_prev_cur=T, cov=cov, n_matches=0, n_inliers=0), turn=True)


def estimate_relative_pose_guided(
    prev: StereoLandmarks,
    cur: StereoLandmarks,
    prev_kp: StereoKeypoints | None,
    cur_kp: StereoKeypoints | None,
    R_cur_prev: Array,
    camera: StereoCamera,
    dt_s: float,
    config: OdometryConfig,
) -> tuple[OdometryResult, bool]:
    """Relative pose of two frames whose rotation is known roughly (:mod:`vision_submaps.mapping.compass`).

    Each landmark (and corner keypoint, where both frames have them) of the previous frame is triangulated,
    rotated by ``R_cur_prev`` and projected into the current left image; it is matched only to the current
    ones within ``compass_window_rad`` of that prediction (the best descriptor, with the ratio test among
    those candidates alone, one previous point per current point), and the pairs are registered as in
    :func:`estimate_relative_pose`. The window absorbs the prior's error and the parallax of a few
    centimetres of translation.

    Returns:
        The estimate with more inliers of the two sets, and whether it came from the keypoints.
    """
    radius = config.compass_window_rad * camera.focal_px
    z_prev, z_cur = stereo_measurements(prev), stereo_measurements(cur)
    pd, cd = prev.descriptor.astype(np.float64), cur.descriptor.astype(np.float64)

    def l2(i: NDArray[np.intp], j: NDArray[np.intp]) -> Array:  # unit descriptors: |a - b|² = 2 - 2 a·b
        return np.sqrt(np.clip(2.0 - 2.0 * np.einsum("ij,ij->i", pd[i], cd[j]), 0.0, None))

    ip, ic = guided_pairs(
        z_prev, z_cur, R_cur_prev, camera, radius, l2, config.ratio_test, config, config.max_descriptor_dist
    )
    best = register_matches(z_prev, z_cur, ip, ic, camera, dt_s, config, "guided matches")
    from_kp = False
    if prev_kp is not None and cur_kp is not None and len(prev_kp) and len(cur_kp):

        def hamming(i: NDArray[np.intp], j: NDArray[np.intp]) -> Array:
            return np.unpackbits(prev_kp.descriptor[i] ^ cur_kp.descriptor[j], axis=1).sum(
                axis=1, dtype=np.float64
            )

        kp_ip, kp_ic = guided_pairs(
            prev_kp.z_px, cur_kp.z_px, R_cur_prev, camera, radius, hamming, config.keypoint_ratio, config
        )
        kcfg = replace(config, pixel_sigma_px=config.keypoint_pixel_sigma_px)
        kp = register_matches(prev_kp.z_px, cur_kp.z_px, kp_ip, kp_ic, camera, dt_s, kcfg, "guided matches")
        if kp.ok and (not best.ok or kp.n_inliers > best.n_inliers):
            best, from_kp = kp, True
    return best, from_kp


def guided_pairs(
    z_prev: Array,
    z_cur: Array,
    R_cur_prev: Array,
    camera: StereoCamera,
    radius_px: float,
    distance: Callable[[NDArray[np.intp], NDArray[np.intp]], Array],
    ratio: float,
    config: OdometryConfig,
    max_distance: float = math.inf,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Matches of previous stereo points to current ones near where a rotation predicts them.

    Args:
        z_prev: (n, 3) previous ``(u_left, v, u_right)`` pixels.
        z_cur: (m, 3) current ones.
        R_cur_prev: (3, 3) the rotation prior (``X_cur = R X_prev``).
        camera: the rectified rig.
        radius_px: search radius around each prediction, pixels.
        distance: ``distance(i, j)``, (k,) descriptor distances of previous points ``i`` to current points ``j``.
        ratio: best / second-best distance among a point's candidates must be below this.
        config: ``min_disparity_px``.
        max_distance: a best candidate farther than this is no match.

    Returns:
        (k,) indices into the previous points and (k,) into the current ones, one previous point per current one.
    """
    e = np.zeros(0, dtype=np.int64)
    ip_all = np.flatnonzero(usable_stereo(z_prev, config.min_disparity_px))
    ic_all = np.flatnonzero(usable_stereo(z_cur, config.min_disparity_px))
    if len(ip_all) == 0 or len(ic_all) == 0:
        return e, e.copy()
    X, _ = triangulate_stereo(camera, z_prev[ip_all])
    z_pred, _, _, X_cur = observe(camera, np.asarray(R_cur_prev, dtype=np.float64).T, np.zeros(3), X)
    front = np.flatnonzero(X_cur[:, 2] > 1e-6)
    near = cKDTree(z_cur[ic_all, :2]).query_ball_point(z_pred[front, :2], radius_px)
    rows = np.repeat(front, [len(n) for n in near])
    if len(rows) == 0:
        return e, e.copy()
    cols = np.concatenate([np.asarray(n, dtype=np.intp) for n in near])
    d = distance(ip_all[rows], ic_all[cols])
    # Each previous point's best candidate, kept if it passes the ratio test against its second best.
    order = np.lexsort((d, rows))
    rows, cols, d = rows[order], cols[order], d[order]
    first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    has_second = np.r_[first[1:], len(rows)] - first > 1
    second = np.where(has_second, d[np.minimum(first + 1, len(d) - 1)], np.inf)
    keep = first[(d[first] <= max_distance) & (~has_second | (d[first] < ratio * second))]
    if len(keep) == 0:
        return e, e.copy()
    # One previous point per current point: the closest in descriptor distance.
    order = np.lexsort((d[keep], cols[keep]))
    keep = keep[order]
    keep = keep[np.r_[True, cols[keep][1:] != cols[keep][:-1]]]
    return ip_all[rows[keep]].astype(np.int64), ic_all[cols[keep]].astype(np.int64)
