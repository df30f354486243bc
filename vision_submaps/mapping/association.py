"""Data association: which of a frame's stereo observations are which landmarks of the local map.

Every map landmark is predicted into the frame (:func:`predict_visible`); an observation is a candidate for a
landmark when the Mahalanobis distance of its stereo innovation passes the χ²(3) gate and its descriptor is
close; among candidates the pair must be the mutual best by descriptor distance and pass a ratio test against
the second-best candidate (:func:`individual_pairs`). Small batches, and every batch after a constant-velocity
prediction, are checked by P3P RANSAC against the landmark positions (:func:`ransac_check`). The batch is then
checked for *joint compatibility* (:func:`joint_compatibility`): while the joint NIS exceeds its χ²(3k) bound
the pair with the largest conditional (leave-one-out) Mahalanobis distance is dropped. This is the batch data
association whose output drives the covisibility graph. When almost nothing was associated, the frame is
registered against the whole local map by descriptor matching + P3P RANSAC (:func:`register_to_map`).

:meth:`vision_submaps.mapping.mapper.LocalMapper._associate` runs these steps in order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.special import chdtri

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.types import StereoLandmarks

from .config import MapperConfig
from .ekf import StereoEkf
from .odometry import OdometryConfig, OdometryResult, match_descriptors, ransac_pnp, register_to_points

Array = NDArray[np.float64]


def chi2_quantile(probability: float, dof: int) -> float:
    """The ``probability`` quantile of χ²(``dof``), as ``scipy.stats.chi2.ppf`` (the inverse survival function
    of ``scipy.special``, without the distribution object: 1.6 µs a call instead of 84 µs, and no import of
    ``scipy.stats``)."""
    return float(chdtri(dof, 1.0 - probability))


@dataclass(frozen=True)
class Association:
    """The associations of one frame, with the batch terms the update reuses."""

    slots: NDArray[np.intp]  # (k,) associated landmark slots
    obs: NDArray[np.intp]  # (k,) associated observation indices
    candidate_obs: NDArray[np.bool_]  # (n_obs,) gated & descriptor-close to some landmark
    visible_slots: NDArray[np.intp]  # landmarks predicted visible
    innovation: Array  # (k, 3) z - ẑ of the associations, pixels
    PHt: Array  # (N, 3k) P H^T of the associations
    S: Array  # (3k, 3k) their joint innovation covariance

    @classmethod
    def empty(cls, n_obs: int, visible_slots: NDArray[np.intp]) -> Association:
        """Nothing associated (no landmark in the map or in view, or no observation)."""
        empty = np.zeros(0, dtype=np.intp)
        return cls(
            empty,
            empty,
            np.zeros(n_obs, bool),
            visible_slots,
            np.zeros((0, 3)),
            np.zeros((0, 0)),
            np.zeros((0, 0)),
        )


@dataclass(frozen=True)
class Prediction:
    """The landmarks predicted visible in a frame, their predicted measurements and Jacobians."""

    slots: NDArray[np.intp]  # (v,) slots of the visible landmarks
    z_hat: Array  # (v, 3) predicted (u_left, v, u_right), pixels
    H_pose: Array  # (v, 3, 6) ∂z/∂(δθ, δp)
    H_point: Array  # (v, 3, 3) ∂z/∂y


def predict_visible(ekf: StereoEkf, camera: StereoCamera, cfg: MapperConfig) -> Prediction:
    """Every landmark of ``ekf`` predicted into the camera; those in front and inside the image margin."""
    z_hat, H_pose, H_point, c = ekf.observe(camera, np.arange(ekf.n_landmarks))
    m = cfg.image_margin_px
    vis = (
        (c[:, 2] > cfg.min_depth_m)
        & (z_hat[:, 0] >= m)
        & (z_hat[:, 0] <= camera.width_px - 1 - m)
        & (z_hat[:, 1] >= m)
        & (z_hat[:, 1] <= camera.height_px - 1 - m)
        & (z_hat[:, 2] >= -m)
    )
    vslots = np.flatnonzero(vis).astype(np.intp)
    return Prediction(vslots, z_hat[vslots], H_pose[vslots], H_point[vslots])


def individual_pairs(
    ekf: StereoEkf,
    pred: Prediction,
    z_obs: Array,
    descriptors: NDArray[np.float32],
    obs: StereoLandmarks,
    meas_cov: Array,
    gate: float,
    cfg: MapperConfig,
    gate_pose_cov: Array | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.intp], NDArray[np.intp]]:
    """Individual gating and descriptor choice (mutual best + ratio test) of visible landmarks and observations.

    Args:
        ekf: the filter after the prediction.
        pred: the visible landmarks (:func:`predict_visible`).
        z_obs: (n_obs, 3) the observations' stereo pixels.
        descriptors: (n, D) the descriptors of all map landmarks (by slot).
        obs: the frame's observations (their descriptors).
        meas_cov: (3, 3) pixel covariance of one stereo observation.
        gate: the χ²(3) bound of the individual test.
        cfg: stage settings (descriptor distance, ratio test).
        gate_pose_cov: (6, 6) added to the pose covariance of the test only.

    Returns:
        ``candidate_obs`` (n_obs,) gated and descriptor-close to some landmark, and the chosen pairs as
        ``rows`` (into the visible landmarks) and ``cols`` (into the observations).
    """
    S = ekf.innovation_cov_blocks(pred.slots, pred.H_pose, pred.H_point, meas_cov)
    if gate_pose_cov is not None:
        S = S + pred.H_pose @ gate_pose_cov @ pred.H_pose.transpose(0, 2, 1)
    S_inv = np.linalg.inv(S)
    nu = z_obs[None, :, :] - pred.z_hat[:, None, :]  # (v, k, 3)
    d2 = np.einsum("vki,vij,vkj->vk", nu, S_inv, nu)
    sim = descriptors[pred.slots].astype(np.float64) @ obs.descriptor.astype(np.float64).T
    ddesc = np.sqrt(np.clip(2.0 - 2.0 * sim, 0.0, None))
    cand = (d2 < gate) & (ddesc <= cfg.max_descriptor_dist)
    candidate_obs = cand.any(axis=0)
    rows, cols = _mutual_best(np.where(cand, ddesc, np.inf), cfg.ratio_test)
    return candidate_obs, rows, cols


def _mutual_best(cost: Array, ratio_test: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs that are each other's cheapest finite entry of ``cost`` (v, k) and pass the ratio test."""
    best_obs = np.argmin(cost, axis=1)
    best_lm = np.argmin(cost, axis=0)
    rows = np.flatnonzero(np.isfinite(cost[np.arange(cost.shape[0]), best_obs]))
    rows = rows[best_lm[best_obs[rows]] == rows]
    cols = best_obs[rows]
    if ratio_test < 1.0 and len(rows):
        d1 = cost[rows, cols]
        c_row = cost[rows].copy()
        c_row[np.arange(len(rows)), cols] = np.inf
        c_col = cost[:, cols].copy()
        c_col[rows, np.arange(len(rows))] = np.inf
        second = np.minimum(c_row.min(axis=1), c_col.min(axis=0))
        ok = d1 < ratio_test * second
        rows, cols = rows[ok], cols[ok]
    return rows, cols


def ransac_check(
    ekf: StereoEkf,
    camera: StereoCamera,
    odo_cfg: OdometryConfig,
    vslots: NDArray[np.intp],
    rows: NDArray[np.intp],
    cols: NDArray[np.intp],
    z_obs: Array,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Keep the pairs consistent with one camera pose (P3P RANSAC on map points ↔ left pixels)."""
    pose = ransac_pnp(ekf.points(vslots[rows])[0], z_obs[cols, :2], camera, odo_cfg)
    if pose is None:
        return rows, cols  # nothing to verify against: the joint-compatibility test decides
    inliers = pose[2]
    if inliers.sum() < 4:
        return rows, cols
    return rows[inliers], cols[inliers]


def joint_compatibility(
    ekf: StereoEkf,
    pred: Prediction,
    rows: NDArray[np.intp],
    cols: NDArray[np.intp],
    z_obs: Array,
    meas_cov: Array,
    joint_probability: float,
    gate_pose_cov: Array | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.intp], Array, Array]:
    """Drop pairs until the batch's joint NIS passes χ²(3k): always the worst leave-one-out pair.

    ``gate_pose_cov`` (6, 6), when given, is added to the pose covariance of the test (see
    :meth:`vision_submaps.mapping.mapper.LocalMapper._associate`); the returned ``S`` is the filter's.

    Returns:
        The kept ``rows`` (into the visible landmarks) and ``cols`` (into the observations), and the
        batch's ``P H^T`` (N, 3k) and ``S`` (3k, 3k) restricted to them (reused by the update).
    """
    H_pose = pred.H_pose
    PHt, S = ekf.joint_terms(pred.slots[rows], H_pose[rows], pred.H_point[rows], meas_cov)
    if len(rows) < 2:
        return rows, cols, PHt, S
    nu = (z_obs[cols] - pred.z_hat[rows]).reshape(-1)
    S_test = S
    if gate_pose_cov is not None:
        Hp = H_pose[rows].reshape(-1, 6)
        S_test = S + Hp @ gate_pose_cov @ Hp.T
    keep = np.arange(len(rows))
    while len(keep) >= 2:
        idx = (3 * keep[:, None] + np.arange(3)).reshape(-1)
        S_k = S_test[np.ix_(idx, idx)]
        nu_k = nu[idx]
        # The joint NIS from a Cholesky factor (a sixth of an inverse's time at 3k = 450); S^-1 only when a pair
        # has to go. S = H P H^T + R is positive definite; the update reports one that is not.
        try:
            L = np.linalg.cholesky(S_k)
        except np.linalg.LinAlgError:
            break
        w = scipy.linalg.solve_triangular(L, nu_k, lower=True, check_finite=False)
        if float(w @ w) <= chi2_quantile(joint_probability, len(idx)):
            break
        S_inv = np.linalg.inv(S_k)
        y = S_inv @ nu_k
        # Conditional Mahalanobis distance of each pair given all the others: y_i^T (S^-1)_ii^-1 y_i.
        Yb = y.reshape(-1, 3)
        blocks = np.stack([S_inv[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(len(keep))])
        cond = np.einsum("ki,kij,kj->k", Yb, np.linalg.inv(blocks), Yb)
        keep = np.delete(keep, int(np.argmax(cond)))
    if len(keep) < len(rows):
        idx = (3 * keep[:, None] + np.arange(3)).reshape(-1)
        PHt, S = PHt[:, idx], S[np.ix_(idx, idx)]
    return rows[keep], cols[keep], PHt, S


def register_to_map(
    ekf: StereoEkf,
    camera: StereoCamera,
    descriptors: NDArray[np.float32],
    obs: StereoLandmarks,
    z_obs: Array,
    max_descriptor_dist: float,
    odo_cfg: OdometryConfig,
) -> OdometryResult | None:
    """Register the frame against all landmarks of the map (relocalisation).

    Returns:
        The registration (``T_prev_cur`` is the camera pose in the map; ``ok`` False when it failed), or
        None when there is nothing to register (no landmark, no observation or too few descriptor matches).
    """
    if ekf.n_landmarks == 0 or len(obs) == 0:
        return None
    a, b, _ = match_descriptors(descriptors, obs.descriptor, max_descriptor_dist, odo_cfg.ratio_test)
    if len(a) < odo_cfg.min_matches:
        return None
    points, cov = ekf.landmark_estimates(a.astype(np.intp))
    return register_to_points(points, cov, z_obs[b], camera, odo_cfg)
