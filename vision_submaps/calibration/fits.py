"""The OpenCV fits of the stereo calibration, each run inside a robust loop that drops outlier views.

:func:`calibrate_camera` fits one camera (``cv2.calibrateCameraExtended``) after :func:`drop_outlier_corners` has
removed single glitched corners; :func:`calibrate_stereo` fits the pair (``cv2.stereoCalibrateExtended``) on the
common corners of the views both cameras used. The robust loop drops the worst view while its RMS is far above
the median and names the dropped views.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration.boards import BoardDetection
from vision_submaps.calibration.types import DISTORTION_MODELS, CalibrationConfig, CameraCalibration
from vision_submaps.core.errors import CalibrationError

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

_DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
_CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)

_Fit = TypeVar("_Fit")
#: One stereo view: board-frame points (N, 3) and their left and right raw image points (N, 2) each.
StereoCorners = tuple[Array, Array, Array]


def usable_view(det: BoardDetection | None, min_corners: int) -> bool:
    """Enough corners, and not all on one line (a degenerate view breaks the homography initialisation)."""
    if det is None or len(det) < min_corners:
        return False
    obj = det.object_points_m[:, :2]
    centred = obj - obj.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    spread = float(np.sqrt(np.mean(np.sum(centred**2, axis=1))))
    return bool(sv[-1] > 1e-3 * max(sv[0], 1e-12) and spread > 0)


def _std_dict(std: Array, n_dist: int) -> dict[str, float]:
    s = np.asarray(std, dtype=np.float64).ravel()
    names = ["fx", "fy", "cx", "cy", *_DIST_NAMES[:n_dist]]
    return {n: float(v) for n, v in zip(names, s[: len(names)], strict=False)}


def _clean_K(K: Array) -> Array:
    """The camera matrix with exact zeros and one where OpenCV leaves round-off (no skew is estimated)."""
    K = np.asarray(K, dtype=np.float64)
    return np.array([[K[0, 0], 0.0, K[0, 2]], [0.0, K[1, 1], K[1, 2]], [0.0, 0.0, 1.0]])


def _pad_dist(d: Array) -> Array:
    """OpenCV wants 4, 5, 8, 12 or 14 coefficients; 4-coefficient models are passed with k3 = 0."""
    return np.pad(d, (0, 1)) if d.size == 4 else d


def _fit_dropping_outliers(
    fit: Callable[[list[int]], tuple[_Fit, Array]],
    names: Sequence[str],
    cfg: CalibrationConfig,
    label: str,
) -> tuple[_Fit, Array, list[int], dict[str, float]]:
    """The robust loop: fit on all views, then drop the worst view and fit again while it is an outlier.

    The worst view is an outlier when its RMS is above ``cfg.outlier_factor`` x the median RMS and above
    ``cfg.outlier_min_px``; at most ``cfg.max_dropped_fraction`` of the views are dropped, and never below
    ``cfg.min_views``.

    Args:
        fit: fits on the given view indices; returns the fit and the per-view RMS of those views, pixels.
        names: (V,) view names.
        cfg: the outlier settings.
        label: who is fitted, for the log (``left camera``, ``stereo``).

    Returns:
        The last fit, its per-view RMS, the indices of the views it used and view name -> RMS (pixels) of the
        dropped views.
    """
    active = list(range(len(names)))
    dropped: dict[str, float] = {}
    max_drop = int(cfg.max_dropped_fraction * len(names))
    while True:
        fitted, view_rms = fit(active)
        med = float(np.median(view_rms))
        worst = int(np.argmax(view_rms))
        is_outlier = view_rms[worst] > cfg.outlier_factor * med and view_rms[worst] > cfg.outlier_min_px
        if not is_outlier or len(dropped) >= max_drop or len(active) - 1 < cfg.min_views:
            return fitted, view_rms, active, dropped
        name = names[active[worst]]
        dropped[name] = float(view_rms[worst])
        logger.info("%s: dropping view %s (RMS %.3f px, median %.3f px)", label, name, view_rms[worst], med)
        del active[worst]


def calibrate_camera(
    names: list[str],
    dets: list[BoardDetection],
    image_size: tuple[int, int],
    cfg: CalibrationConfig,
    side: str,
) -> CameraCalibration:
    """Calibrate one camera with the robust loop that drops the worst view while it is an outlier."""
    flags, n_dist = DISTORTION_MODELS[cfg.model]

    def fit(active: list[int]) -> tuple[tuple[Any, ...], Array]:
        obj = [dets[i].object_points_m.astype(np.float32) for i in active]
        img = [dets[i].image_points_px.astype(np.float32) for i in active]
        try:
            rms, K, D, _, _, std_in, _, pve = cv2.calibrateCameraExtended(
                obj, img, image_size, None, None, flags=flags, criteria=_CALIB_CRITERIA
            )
        except cv2.error as exc:
            raise CalibrationError(
                Path(side),
                f"OpenCV could not calibrate the {side} camera: {str(exc).strip().splitlines()[-1]}",
            ) from None
        return (rms, K, D, std_in), np.asarray(pve, dtype=np.float64).ravel()

    (rms, K, D, std_in), errors, active, dropped = _fit_dropping_outliers(fit, names, cfg, f"{side} camera")
    return CameraCalibration(
        K=_clean_K(K),
        dist=np.asarray(D, dtype=np.float64).ravel()[:n_dist].copy(),
        rms_px=float(rms),
        per_view_rms_px={names[i]: float(e) for i, e in zip(active, errors, strict=True)},
        used_views=tuple(names[i] for i in active),
        dropped_views=dropped,
        std=_std_dict(std_in, n_dist),
        n_corners=int(sum(len(dets[i]) for i in active)),
    )


def drop_outlier_corners(
    dets: list[BoardDetection | None],
    idx: list[int],
    image_size: tuple[int, int],
    cfg: CalibrationConfig,
    side: str,
) -> list[BoardDetection | None]:
    """Remove single corners whose residual after a first calibration exceeds ``corner_outlier_factor`` x RMS.

    With Gaussian corner noise a residual above 3x the RMS has a probability of about exp(-9); such corners are
    detection glitches (e.g. a ChArUco corner interpolated next to a misread marker). Chessboard views that
    lose a corner keep the others (views are matched by corner id in the stereo step).
    """
    flags, _ = DISTORTION_MODELS[cfg.model]
    obj = [dets[i].object_points_m.astype(np.float32) for i in idx]  # type: ignore[union-attr]
    img = [dets[i].image_points_px.astype(np.float32) for i in idx]  # type: ignore[union-attr]
    try:
        rms, K, D, rvecs, tvecs = cv2.calibrateCamera(obj, img, image_size, None, None, flags=flags)
    except cv2.error:
        return dets  # the main calibration reports the failure with its message
    out = list(dets)
    n_dropped = 0
    for k, i in enumerate(idx):
        det = dets[i]
        if det is None:  # idx holds usable views only
            continue
        proj, _ = cv2.projectPoints(det.object_points_m, rvecs[k], tvecs[k], K, D)
        res = np.linalg.norm(proj.reshape(-1, 2) - det.image_points_px, axis=1)
        keep = res <= cfg.corner_outlier_factor * max(float(rms), 1e-6)
        if not keep.all():
            n_dropped += int((~keep).sum())
            out[i] = BoardDetection(det.ids[keep], det.image_points_px[keep], det.object_points_m[keep])
    if n_dropped:
        logger.info(
            "%s camera: dropped %d outlier corners (> %.1f x RMS %.3f px)",
            side,
            n_dropped,
            cfg.corner_outlier_factor,
            rms,
        )
    return out


@dataclass(frozen=True)
class StereoFit:
    """The last fit of the stereo robust loop; intrinsics and distortion cleaned as in the rig file."""

    rms_px: float  # RMS over both cameras, pixels
    K1: Array  # (3, 3) left camera matrix, pixels
    D1: Array  # (k,) left distortion coefficients, k by model
    K2: Array  # (3, 3) right camera matrix, pixels
    D2: Array  # (k,) right distortion coefficients
    R: Array  # (3, 3) right-from-left rotation
    T: Array  # (3,) right-from-left translation, metres
    rvecs: Sequence[Array]  # per used view: left-camera board rotation vector
    tvecs: Sequence[Array]  # per used view: left-camera board translation, metres
    per_view_rms_px: Array  # (len(active), 2) left and right RMS of each used view, pixels
    active: list[int]  # indices of the used views among the stereo views
    dropped: dict[str, float]  # view name -> RMS (pixels, both cameras) when dropped

    def opencv_cameras(self) -> tuple[Array, Array, Array, Array]:
        """``(K1, D1, K2, D2)`` with the distortion padded as OpenCV takes it (see :func:`_pad_dist`)."""
        return self.K1, _pad_dist(self.D1), self.K2, _pad_dist(self.D2)


def calibrate_stereo(
    stereo_names: list[str],
    triples: list[StereoCorners],
    left: CameraCalibration,
    right: CameraCalibration,
    image_size: tuple[int, int],
    config: CalibrationConfig,
    source: str,
) -> StereoFit:
    """Calibrate the pair (``cv2.stereoCalibrateExtended``) with the robust loop over the stereo views."""
    flags, n_dist = DISTORTION_MODELS[config.model]
    s_flags = (
        cv2.CALIB_FIX_INTRINSIC if config.stereo_mode == "fix" else cv2.CALIB_USE_INTRINSIC_GUESS | flags
    )

    def fit(active: list[int]) -> tuple[tuple[Any, Array], Array]:
        obj_l = [triples[i][0].astype(np.float32) for i in active]
        img_l = [triples[i][1].astype(np.float32) for i in active]
        img_r = [triples[i][2].astype(np.float32) for i in active]
        try:
            out = cv2.stereoCalibrateExtended(
                obj_l,
                img_l,
                img_r,
                left.K.copy(),
                _pad_dist(left.dist),
                right.K.copy(),
                _pad_dist(right.dist),
                image_size,
                None,
                None,
                flags=s_flags,
                criteria=_CALIB_CRITERIA,
            )
        except cv2.error as exc:
            raise CalibrationError(
                source, f"OpenCV stereo calibration failed: {str(exc).strip().splitlines()[-1]}"
            ) from None
        pve = np.asarray(out[-1], dtype=np.float64).reshape(-1, 2)
        return (out, pve), np.sqrt(np.mean(pve**2, axis=1))

    (out, pve), _, active, dropped = _fit_dropping_outliers(fit, stereo_names, config, "stereo")
    s_rms, K1, D1, K2, D2, R, T, _, _, rvecs, tvecs, _ = out
    return StereoFit(
        rms_px=float(s_rms),
        K1=_clean_K(K1),
        D1=np.asarray(D1, np.float64).ravel()[:n_dist].copy(),
        K2=_clean_K(K2),
        D2=np.asarray(D2, np.float64).ravel()[:n_dist].copy(),
        R=np.asarray(R, np.float64),
        T=np.asarray(T, np.float64).ravel(),
        rvecs=rvecs,
        tvecs=tvecs,
        per_view_rms_px=pve,
        active=active,
        dropped=dropped,
    )
