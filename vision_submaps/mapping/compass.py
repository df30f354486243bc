"""The rotation between two frames from whole-image alignment: the odometry's prior when a camera turns fast.

When a camera turns on the spot (a U-turn at the end of a corridor, a sharp turn through a door) the views of
two consecutive frames may overlap by only a third of the image. Descriptor matching between the two frames
then finds too few pairs: most landmarks of one frame are outside the other, and the ratio test over the whole
image rejects the few that remain among look-alikes. Constant velocity, the fallback, carries on the turn
rate of the frame before, and a turn that accelerates (36° then 56° in two frames at 20 Hz, measured) leaves
a heading error that nothing later corrects.

A turn is what whole images show best: under a pure rotation ``R`` the previous image maps to the current one
by the homography ``K R K^-1``, whatever the depth of the scene. :func:`align_rotation` searches the rotation
about the camera's vertical axis (the turn of a walking person, a wheeled robot or a level drone) over the
whole range the two fields of view can share, scoring each candidate by the normalised cross-correlation of
the two :class:`~vision_submaps.core.types.Thumbnail` images over their overlap, then refines yaw, pitch and
roll by coordinate descent. The translation between frames (centimetres) only shifts near points by a few
thumbnail pixels, which the smoothing absorbs.

The result is accepted only when the alignment is good (NCC at least ``min_ncc``, 0.9, over at least
``min_overlap`` of the image) and unambiguous (no other local maximum of the yaw profile within ``margin``
of the best: a plain wall aligns with itself at every angle and repeated tiles at several). The map stage
(:func:`vision_submaps.mapping.prediction.frame_odometry`) then uses it to predict where each landmark and
corner of the previous frame reappears and matches inside that window only
(:func:`vision_submaps.mapping.prediction.estimate_relative_pose_guided`), which the usual P3P RANSAC and
stereo refinement verify; when even that keeps too few matches, the rotation itself gives the prediction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.types import Thumbnail

Array = NDArray[np.float64]

#: Yaw step of the coarse search on the half-size thumbnails, radians (2° is about one pixel there at f = 50).
COARSE_STEP_RAD = math.radians(2.0)
#: The coarse profile (half size, 2° steps) may sit this far below the refined NCC of the same turn.
COARSE_SLACK = 0.15
#: Gaussian smoothing of the thumbnails before alignment, pixels: the translation between frames (a few
#: centimetres) moves near points by a thumbnail pixel or two, which it absorbs.
SMOOTH_PX = 1.0
#: Steps of the coordinate-descent refinement on the thumbnails, radians.
REFINE_STEPS_RAD = tuple(math.radians(s) for s in (1.0, 0.5, 0.25, 0.125))


@dataclass(frozen=True)
class CompassResult:
    """The rotation between two frames from their thumbnails.

    Attributes:
        ok: an alignment passed the checks (``R_cur_prev`` is identity otherwise).
        R_cur_prev: (3, 3) rotation taking previous-camera coordinates into the current camera
            (``X_cur = R X_prev`` for a pure rotation).
        ncc: normalised cross-correlation of the aligned thumbnails over their overlap.
        reason: why it failed ("" when ok).
    """

    ok: bool
    R_cur_prev: Array
    ncc: float
    reason: str = ""


def _intrinsics(camera: StereoCamera, sx: float, sy: float) -> Array:
    """The camera matrix of an image resampled by ``(sx, sy)`` (pixel centres kept)."""
    return np.array(
        [
            [camera.fx_px * sx, 0.0, (camera.cx_px + 0.5) * sx - 0.5],
            [0.0, camera.fy_px * sy, (camera.cy_px + 0.5) * sy - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )


class _Scorer:
    """NCC of ``prev`` warped by ``K R K^-1`` against ``cur``, over the pixels the warp covers."""

    def __init__(self, prev: NDArray[np.float32], cur: NDArray[np.float32], K: Array, min_overlap: float):
        self.prev, self.cur, self.K, self.Ki = prev, cur, K, np.linalg.inv(K)
        self.ones = np.ones_like(prev)
        self.size = (cur.shape[1], cur.shape[0])
        self.min_overlap = min_overlap

    def __call__(self, rotvec: Array) -> float:
        H = self.K @ Rotation.from_rotvec(rotvec).as_matrix() @ self.Ki
        warped = cv2.warpPerspective(self.prev, H, self.size, flags=cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(self.ones, H, self.size, flags=cv2.INTER_NEAREST) > 0.5
        if mask.mean() < self.min_overlap:
            return -1.0
        a = warped[mask].astype(np.float64)
        b = self.cur[mask].astype(np.float64)
        a -= a.mean()
        b -= b.mean()
        den = math.sqrt(float(a @ a) * float(b @ b))
        return float(a @ b) / den if den > 0 else -1.0


def align_rotation(
    prev: Thumbnail,
    cur: Thumbnail,
    camera: StereoCamera,
    min_ncc: float = 0.9,
    min_overlap: float = 0.2,
    margin: float = 0.05,
) -> CompassResult:
    """The rotation between two frames that best aligns their thumbnails (see the module docstring).

    Args:
        prev: thumbnail of the previous frame's left image.
        cur: thumbnail of the current frame's left image (same size).
        camera: the rectified rig the full images belong to.
        min_ncc: an alignment below this NCC is rejected.
        min_overlap: the yaw range searched keeps at least this fraction of the image in both views.
        margin: another local maximum of the coarse yaw profile within this NCC of the best is an ambiguity.

    Returns:
        The rotation with its NCC; ``ok`` False with a reason when the checks fail.
    """
    eye = np.eye(3)
    if prev.image.shape != cur.image.shape:
        return CompassResult(False, eye, 0.0, "thumbnails differ in size")
    img_prev, img_cur = (cv2.GaussianBlur(t.image.astype(np.float32), (0, 0), SMOOTH_PX) for t in (prev, cur))
    # 1. Coarse yaw profile on half-size thumbnails, over every yaw that leaves min_overlap shared.
    half_prev, half_cur = cv2.pyrDown(img_prev), cv2.pyrDown(img_cur)
    h, w = img_cur.shape
    K_half = _intrinsics(camera, cur.scale_x * half_cur.shape[1] / w, cur.scale_y * half_cur.shape[0] / h)
    coarse = _Scorer(half_prev, half_cur, K_half, min_overlap)
    reach = camera.horizontal_fov_rad * (1.0 - min_overlap)
    yaws = np.arange(-reach, reach + 1e-9, COARSE_STEP_RAD)
    profile = np.array([coarse(np.array([0.0, y, 0.0])) for y in yaws])
    k = int(np.argmax(profile))
    best = float(profile[k])
    if best < min_ncc - COARSE_SLACK:  # the refinement gains less than this
        return CompassResult(False, eye, best, f"no alignment (best NCC {best:.2f} < {min_ncc})")
    padded = np.concatenate([[-np.inf], profile, [-np.inf]])
    peaks = np.flatnonzero((padded[1:-1] >= padded[:-2]) & (padded[1:-1] >= padded[2:]))
    rivals = peaks[(np.abs(peaks - k) > 1) & (profile[peaks] >= best - margin)]
    if len(rivals):
        y2 = math.degrees(float(yaws[rivals[0]]))
        return CompassResult(
            False, eye, best, f"ambiguous turn ({math.degrees(float(yaws[k])):.0f}° or {y2:.0f}°)"
        )
    # 2. Yaw, pitch and roll refined by coordinate descent on the full thumbnails: at each step size, each
    # axis moves once if a move of that size up or down scores better (the steps halve from half the coarse
    # step, so the yaw reaches any angle between coarse samples, pitch and roll up to 1.9°).
    fine = _Scorer(img_prev, img_cur, _intrinsics(camera, cur.scale_x, cur.scale_y), min_overlap)
    rv = np.array([0.0, float(yaws[k]), 0.0])
    score = fine(rv)
    for step, axis in ((s, a) for s in REFINE_STEPS_RAD for a in (1, 0, 2)):
        for trial in (rv + step * np.eye(3)[axis], rv - step * np.eye(3)[axis]):
            if (s := fine(trial)) > score:
                rv, score = trial, s
                break
    if score < min_ncc:
        return CompassResult(False, eye, score, f"no alignment (NCC {score:.2f} < {min_ncc})")
    return CompassResult(True, Rotation.from_rotvec(rv).as_matrix(), score)
