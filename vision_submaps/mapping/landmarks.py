"""Landmark bookkeeping of the local map: per-landmark counters, creation, removal and pruning.

Unassociated observations that are unambiguous (not a candidate of any landmark) with enough stereo parallax
(``min_init_parallax_rad``) become new landmarks with full cross-covariance, best quality first. A landmark is
removed when it was predicted visible in at least ``removal_min_visible`` frames (after the one that created
it) and found in less than ``removal_min_found_ratio`` of them. The map is capped at ``max_landmarks``: the
weakest landmarks (not seen in this frame first, then lowest found/visible ratio, then fewest detections) go.
Cartesian landmarks get their initial pixel covariance re-evaluated at their first re-observation.

:class:`LandmarkBookkeeping` holds these steps for :class:`vision_submaps.mapping.mapper.LocalMapper`, which
inherits it: the per-landmark arrays are attributes of the mapper, aligned with the filter's landmark slots.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import VisionSubmapsError
from vision_submaps.core.types import StereoLandmarks

from .config import MapperConfig
from .ekf import StereoEkf
from .observation import triangulate_stereo

Array = NDArray[np.float64]
IdArray = NDArray[np.int64]


class LandmarkBookkeeping:
    """The landmark-management part of :class:`vision_submaps.mapping.mapper.LocalMapper` (a mixin).

    Per landmark, aligned with the filter's slots: ``_ids`` (unique over the mapper's life), ``_desc`` (the
    descriptor of the latest association), ``_n_found`` / ``_n_vis`` (frames associated / predicted visible,
    not counting the creation), ``_last_found`` (frame index of the latest association, -1 never) and, with the
    initial-covariance re-check on, ``_init_z`` / ``_pending`` (creation pixels, first re-observation to come).
    """

    camera: StereoCamera
    config: MapperConfig
    ekf: StereoEkf
    _meas_cov: Array
    _recheck: bool
    _next_id: int
    _ids: IdArray
    _desc: NDArray[np.float32]
    _n_found: IdArray
    _n_vis: IdArray
    _last_found: IdArray
    _init_z: Array | None
    _pending: NDArray[np.bool_] | None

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
        self._init_z = np.zeros((n, 3)) if self._recheck else None
        self._pending = np.zeros(n, dtype=bool) if self._recheck else None

    def _slots_of(self, ids: IdArray) -> NDArray[np.intp]:
        order = np.argsort(self._ids)
        pos = np.searchsorted(self._ids[order], ids)
        pos = np.clip(pos, 0, max(len(order) - 1, 0))
        if len(ids) and (len(order) == 0 or np.any(self._ids[order][pos] != ids)):
            missing = sorted(set(ids.tolist()) - set(self._ids.tolist()))
            raise VisionSubmapsError(f"landmark ids not in the active local map: {missing[:10]}")
        return order[pos].astype(np.intp)

    def _manage(
        self,
        frame_index: int,
        obs: StereoLandmarks,
        z_obs: Array,
        matched_slots: NDArray[np.intp],
        matched_obs: NDArray[np.intp],
        candidate_obs: NDArray[np.bool_],
        visible: NDArray[np.intp],
    ) -> tuple[IdArray, IdArray, NDArray[np.intp], IdArray]:
        """Counters, descriptors and parametrisation of the associated landmarks; creation, removal, pruning.

        Returns:
            The ids of the associated landmarks, the new ids and their observations, the removed ids.
        """
        cfg = self.config
        matched_ids = self._ids[matched_slots].copy()
        self._n_vis[visible] += 1
        self._n_found[matched_slots] += 1
        self._last_found[matched_slots] = frame_index
        if len(matched_slots):
            self._desc[matched_slots] = obs.descriptor[matched_obs]
            if cfg.cartesian_linearity_index > 0:
                lin = self.ekf.linearity_index(matched_slots)
                self.ekf.to_cartesian(matched_slots[lin < cfg.cartesian_linearity_index])
        matched_now = np.zeros(self.ekf.n_landmarks, dtype=bool)
        matched_now[matched_slots] = True
        ratio = self._n_found / np.maximum(self._n_vis, 1)
        failing = (
            (self._n_vis >= cfg.removal_min_visible) & (ratio < cfg.removal_min_found_ratio) & ~matched_now
        ) | self.ekf.beyond_infinity()
        new_ids, new_obs = self._initialise(frame_index, obs, z_obs, matched_obs, candidate_obs)
        failing = np.concatenate([failing, np.zeros(len(new_ids), dtype=bool)])
        # One removal per frame (each costs a copy of P): the failing landmarks and, above the cap, the weakest.
        removed_ids = self._remove(np.flatnonzero(failing | self._weakest(frame_index, failing)))
        return matched_ids, new_ids, new_obs, removed_ids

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
        n = self.ekf.n_landmarks
        out = np.zeros(n, dtype=bool)
        excess = int(n - failing.sum()) - self.config.max_landmarks
        if excess <= 0:
            return out
        seen_now = self._last_found == frame_index  # associated or created in this frame
        ratio = self._n_found / np.maximum(self._n_vis, 1)
        # lexsort: the last key is the primary one. Weakest first: not seen now, low ratio, few detections.
        order = np.lexsort((self._n_found, ratio, seen_now))
        order = order[~failing[order]]
        out[order[:excess]] = True
        return out
