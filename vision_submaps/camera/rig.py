"""Stereo rig model: intrinsics, distortion, extrinsics and rectification of a calibrated stereo pair.

Two lens models: OpenCV's radial-tangential (``cv2.stereoRectify``) and the equidistant fisheye model
(Kannala-Brandt ``k1..k4``, ``cv2.fisheye``; Kalibr's and TUM-VI's "equidistant"). Both cameras of a rig use
the same model.

A :class:`StereoRig` is validated on construction (one :class:`~vision_submaps.core.errors.CalibrationError`
naming the source and the field) and computes its rectification when first asked. The rig file formats live
beside it: :mod:`~vision_submaps.camera.opencv_yaml` (the project's rig YAML, ``read_rig``/``write_rig``),
:mod:`~vision_submaps.camera.dataset_rigs` (EuRoC, KITTI and Kalibr) and :mod:`~vision_submaps.camera.any_rig`
(any of them, detected from the path).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import CalibrationError
from vision_submaps.core.geometry import is_rotation

Array = NDArray[np.float64]

#: Lens models of :class:`StereoRig` (``distortion_model``).
DISTORTION_MODELS = ("radtan", "equidistant")
#: Per model: its name in EuRoC/Kalibr files, the coefficient counts those files may hold (0: an ideal lens),
#: and how a message says them.
_MODEL_FILE_FORMS = {
    "radtan": ("radial-tangential", (0, 4, 5), "4 or 5 coefficients"),
    "equidistant": ("equidistant", (0, 4), "4 coefficients (k1..k4)"),
}
#: Convergence of the iterative point undistortion (the default runs 5 iterations without checking).
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
#: Tolerances under which a rig counts as already rectified (images pass through untouched).
_RECTIFIED_ROT_TOL = 1e-9
_RECTIFIED_TRANS_TOL = 1e-9


@dataclass(frozen=True)
class Rectification:
    """Rectification of a stereo rig (``cv2.stereoRectify`` with ``CALIB_ZERO_DISPARITY`` and alpha = 0).

    Attributes:
        R1: (3, 3) rotation from the raw left camera frame to the rectified left camera frame.
        R2: (3, 3) rotation from the raw right camera frame to the rectified right camera frame.
        P1: (3, 4) projection of rectified-left-frame points into the rectified left image.
        P2: (3, 4) projection of rectified-left-frame points into the rectified right image,
            ``P2[0, 3] = -focal_px * baseline_m``.
        Q: (4, 4) disparity-to-depth matrix.
    """

    R1: Array
    R2: Array
    P1: Array
    P2: Array
    Q: Array


@dataclass(frozen=True, eq=False)
class StereoRig:
    """A calibrated stereo pair. Validated on construction (raises :class:`CalibrationError`).

    Attributes:
        K_left: (3, 3) left camera matrix, pixels.
        dist_left: (k,) left distortion coefficients in OpenCV order (k1, k2, p1, p2[, k3, ...]).
        K_right: (3, 3) right camera matrix, pixels.
        dist_right: (k,) right distortion coefficients.
        R_right_left: (3, 3) rotation of the right camera from the left: ``p_right = R p_left + t``.
        t_right_left_m: (3,) translation of the same transform, metres (≈ (-baseline, 0, 0) for a
            horizontal rig with the right camera on the right).
        image_size: (width, height) of both images, pixels.
        source: where the rig came from (a file name), used in error messages only.
        distortion_model: the lens model of both cameras: ``"radtan"`` (OpenCV's radial-tangential, k1 k2 p1
            p2 [k3 ...]) or ``"equidistant"`` (fisheye, Kannala-Brandt k1 k2 k3 k4, ``cv2.fisheye``; the
            model Kalibr calls equidistant, e.g. TUM-VI's).
    """

    K_left: Array
    dist_left: Array
    K_right: Array
    dist_right: Array
    R_right_left: Array
    t_right_left_m: Array
    image_size: tuple[int, int]
    source: str = field(default="<rig>", compare=False)
    distortion_model: str = "radtan"

    def __post_init__(self) -> None:
        def fix(name: str, shape: tuple[int, ...] | None) -> None:
            # An owned, contiguous copy: cv2.fisheye refuses views such as a column of a 4x4 transform.
            value = np.array(getattr(self, name), dtype=np.float64)
            if shape is None:
                value = value.reshape(-1)
                if value.size not in (0, 4, 5, 8, 12, 14):
                    raise CalibrationError(
                        self.source, f"{name} has {value.size} coefficients (want 4, 5, 8, 12 or 14)"
                    )
            elif value.size != int(np.prod(shape)):
                raise CalibrationError(self.source, f"{name} has shape {value.shape}, expected {shape}")
            else:
                value = value.reshape(shape)
            if not np.all(np.isfinite(value)):
                raise CalibrationError(self.source, f"{name} has non-finite values")
            object.__setattr__(self, name, value)

        if self.distortion_model not in DISTORTION_MODELS:
            raise CalibrationError(
                self.source,
                f"distortion model {self.distortion_model!r} is not one of {', '.join(DISTORTION_MODELS)}",
            )
        for name, shape in (
            ("K_left", (3, 3)),
            ("K_right", (3, 3)),
            ("dist_left", None),
            ("dist_right", None),
            ("R_right_left", (3, 3)),
            ("t_right_left_m", (3,)),
        ):
            fix(name, shape)
        if self.distortion_model == "equidistant":
            _, sizes, need = _MODEL_FILE_FORMS["equidistant"]
            for name in ("dist_left", "dist_right"):
                d = getattr(self, name)
                if d.size not in sizes:
                    raise CalibrationError(
                        self.source, f"{name} has {d.size} coefficients; the equidistant model needs {need}"
                    )
                object.__setattr__(self, name, d if d.size else np.zeros(4))
        width, height = (int(v) for v in self.image_size)
        if width <= 0 or height <= 0:
            raise CalibrationError(self.source, f"image size {width}x{height} is not positive")
        object.__setattr__(self, "image_size", (width, height))
        for name in ("K_left", "K_right"):
            _check_camera_matrix(self.source, getattr(self, name), name)
        if not is_rotation(self.R_right_left, tol=1e-4):
            raise CalibrationError(self.source, "R (right-from-left rotation) is not a rotation matrix")
        if np.linalg.norm(self.t_right_left_m) < 1e-6:
            raise CalibrationError(
                self.source, "T (right-from-left translation) is zero: the baseline must be > 0"
            )

    def allclose(self, other: StereoRig, atol: float = 1e-9) -> bool:
        """True when both rigs have the same image size and numerically equal calibration (within ``atol``)."""
        if self.image_size != other.image_size or self.distortion_model != other.distortion_model:
            return False
        pairs = [
            (self.K_left, other.K_left),
            (self.K_right, other.K_right),
            (self.R_right_left, other.R_right_left),
            (self.t_right_left_m, other.t_right_left_m),
        ]
        for a, b in ((self.dist_left, other.dist_left), (self.dist_right, other.dist_right)):
            n = max(a.size, b.size)  # 4 and 5 coefficients with k3 = 0 describe the same lens
            pairs.append((np.pad(a, (0, n - a.size)), np.pad(b, (0, n - b.size))))
        return all(np.allclose(a, b, atol=atol, rtol=0) for a, b in pairs)

    # ------------------------------------------------------------------ construction
    @classmethod
    def rectified(
        cls,
        width: int,
        height: int,
        focal_px: float,
        baseline_m: float,
        cx_px: float | None = None,
        cy_px: float | None = None,
        source: str = "<rig>",
    ) -> StereoRig:
        """An ideal rectified rig: equal pinhole cameras, no distortion, right camera ``baseline_m`` to the right.

        Args:
            width: image width, pixels.
            height: image height, pixels.
            focal_px: focal length (fx = fy), pixels.
            baseline_m: distance between the optical centres, metres (> 0).
            cx_px: principal point x, pixels; default ``(width - 1) / 2``.
            cy_px: principal point y, pixels; default ``(height - 1) / 2``.
            source: a name for error messages.
        """
        cx = (width - 1) / 2.0 if cx_px is None else cx_px
        cy = (height - 1) / 2.0 if cy_px is None else cy_px
        K = np.array([[focal_px, 0.0, cx], [0.0, focal_px, cy], [0.0, 0.0, 1.0]])
        if not baseline_m > 0:
            raise CalibrationError(source, f"baseline {baseline_m} m must be > 0")
        return cls(
            K,
            np.zeros(5),
            K.copy(),
            np.zeros(5),
            np.eye(3),
            np.array([-baseline_m, 0.0, 0.0]),
            (width, height),
            source,
        )

    # ------------------------------------------------------------------ rectification
    @property
    def is_rectified(self) -> bool:
        """True when the images are already rectified: pinhole cameras without distortion (a fisheye lens is
        never one), parallel axes, equal K, horizontal baseline."""
        t = self.t_right_left_m
        return bool(
            self.distortion_model == "radtan"
            and np.all(np.abs(self.dist_left) < 1e-12)
            and np.all(np.abs(self.dist_right) < 1e-12)
            and np.allclose(self.R_right_left, np.eye(3), atol=_RECTIFIED_ROT_TOL)
            and np.allclose(self.K_left, self.K_right, atol=1e-9)
            and abs(self.K_left[0, 1]) < 1e-12
            and abs(t[1]) < _RECTIFIED_TRANS_TOL
            and abs(t[2]) < _RECTIFIED_TRANS_TOL
            and t[0] < 0
        )

    @functools.cached_property
    def rectification(self) -> Rectification:
        """R1, R2, P1, P2, Q of this rig; identity/pass-through for an already rectified rig."""
        if self.is_rectified:
            K = self.K_left
            b = -float(self.t_right_left_m[0])
            P1 = np.hstack([K, np.zeros((3, 1))])
            P2 = P1.copy()
            P2[0, 3] = -K[0, 0] * b
            f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
            Q = np.array([[1, 0, 0, -cx], [0, 1, 0, -cy], [0, 0, 0, f], [0, 0, 1.0 / b, 0]], dtype=np.float64)
            return Rectification(np.eye(3), np.eye(3), P1, P2, Q)
        pair = (
            self.K_left,
            self.dist_left,
            self.K_right,
            self.dist_right,
            self.image_size,
            self.R_right_left,
            self.t_right_left_m.reshape(3, 1),
        )
        if self.distortion_model == "equidistant":
            # Balance 0 keeps only what both fisheye images see, as alpha 0 below. Its focal length can be
            # far below the lenses' (60 px for TUM-VI's 190 px: a 154° pinhole view, a third of the centre's
            # resolution), so the rectified focal length is kept at the lenses' own at least: the centre keeps
            # its detail and the periphery, which a pinhole image cannot hold anyway, is cut.
            f_lens = float(min(self.K_left[0, 0], self.K_left[1, 1], self.K_right[0, 0], self.K_right[1, 1]))

            def fisheye(fov_scale: float) -> tuple[Array, ...]:
                return tuple(
                    cv2.fisheye.stereoRectify(
                        *pair,
                        cv2.CALIB_ZERO_DISPARITY,
                        newImageSize=self.image_size,
                        balance=0.0,
                        fov_scale=fov_scale,
                    )
                )

            R1, R2, P1, P2, Q = fisheye(1.0)
            if P1[0, 0] < f_lens:  # the new focal length is the balance's divided by fov_scale
                R1, R2, P1, P2, Q = fisheye(float(P1[0, 0]) / f_lens)
        else:
            R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(*pair, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0.0)
        if abs(P2[1, 3]) > abs(P2[0, 3]):
            raise CalibrationError(
                self.source,
                "the rig is vertical (cameras above each other); only horizontal rigs are supported",
            )
        if P2[0, 3] >= 0:
            raise CalibrationError(
                self.source, "the right camera is to the left of the left camera (swap left and right)"
            )
        rect = Rectification(*(np.asarray(m, dtype=np.float64) for m in (R1, R2, P1, P2, Q)))
        if not all(np.all(np.isfinite(m)) for m in (rect.R1, rect.R2, rect.P1, rect.P2, rect.Q)):
            raise CalibrationError(self.source, "rectification produced non-finite matrices")
        return rect

    @property
    def R1(self) -> Array:
        return self.rectification.R1

    @property
    def R2(self) -> Array:
        return self.rectification.R2

    @property
    def P1(self) -> Array:
        return self.rectification.P1

    @property
    def P2(self) -> Array:
        return self.rectification.P2

    @property
    def Q(self) -> Array:
        return self.rectification.Q

    @property
    def K_rect(self) -> Array:
        """(3, 3) camera matrix of the rectified left (and right) image."""
        return self.rectification.P1[:, :3].copy()

    @property
    def focal_px(self) -> float:
        """Rectified focal length, pixels."""
        return float(self.rectification.P1[0, 0])

    @property
    def cx_px(self) -> float:
        """Rectified principal point x of the left image, pixels."""
        return float(self.rectification.P1[0, 2])

    @property
    def cy_px(self) -> float:
        """Rectified principal point y, pixels."""
        return float(self.rectification.P1[1, 2])

    @property
    def baseline_m(self) -> float:
        """Rectified baseline, metres."""
        P2 = self.rectification.P2
        return float(-P2[0, 3] / P2[0, 0])

    @property
    def T_rectleft_left(self) -> Array:
        """(4, 4) transform from the raw left camera frame to the rectified left camera frame (rotation R1)."""
        T = np.eye(4)
        T[:3, :3] = self.rectification.R1
        return T

    @functools.cached_property
    def _maps(
        self,
    ) -> tuple[tuple[NDArray[np.int16], NDArray[np.uint16]], tuple[NDArray[np.int16], NDArray[np.uint16]]]:
        rect = self.rectification
        init = (
            cv2.fisheye.initUndistortRectifyMap
            if self.distortion_model == "equidistant"
            else cv2.initUndistortRectifyMap
        )
        left = init(self.K_left, self.dist_left, rect.R1, rect.P1, self.image_size, cv2.CV_16SC2)
        right = init(self.K_right, self.dist_right, rect.R2, rect.P2, self.image_size, cv2.CV_16SC2)
        return (left[0], left[1]), (right[0], right[1])

    def rectify_points(self, points_px: Array, side: str = "left") -> Array:
        """Raw image points of one camera → their pixel coordinates in the rectified image of that camera.

        Args:
            points_px: (N, 2) raw image points, pixels.
            side: ``"left"`` or ``"right"``.

        Returns:
            (N, 2) float64 rectified pixel coordinates.
        """
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        rect = self.rectification
        K, D, R, P = (
            (self.K_left, self.dist_left, rect.R1, rect.P1)
            if side == "left"
            else (self.K_right, self.dist_right, rect.R2, rect.P2)
        )
        if self.distortion_model == "equidistant":
            out = cv2.fisheye.undistortPoints(pts, K, D, R=R, P=P, criteria=_UNDISTORT_CRITERIA)
        else:
            out = cv2.undistortPoints(pts, K, D, R=R, P=P, criteria=_UNDISTORT_CRITERIA)
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)

    def rectified_rig(self) -> StereoRig:
        """The ideal rig that describes this rig's rectified images (what ``rectify`` writes next to them)."""
        return StereoRig.rectified(
            self.image_size[0],
            self.image_size[1],
            self.focal_px,
            self.baseline_m,
            self.cx_px,
            self.cy_px,
            self.source,
        )

    def image_size_problem(self, width: int, height: int) -> str | None:
        """Why images of ``width`` x ``height`` pixels cannot be used with this rig, or None when they fit."""
        w, h = self.image_size
        if (int(width), int(height)) == (w, h):
            return None
        return f"the images are {width}x{height} but the rig ({self.source}) is calibrated for {w}x{h}"

    def rectify_pair(
        self, left: NDArray[np.uint8], right: NDArray[np.uint8]
    ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """Rectify a raw stereo pair (bilinear); an already rectified rig returns the images untouched.

        Args:
            left: (H, W) or (H, W, 3) left image.
            right: right image of the same size.

        Raises:
            CalibrationError: the images do not have the rig's size.
        """
        w, h = self.image_size
        for name, img in (("left", left), ("right", right)):
            if img.shape[1] != w or img.shape[0] != h:
                raise CalibrationError(
                    self.source,
                    f"{name} image is {img.shape[1]}x{img.shape[0]} but the rig is calibrated for {w}x{h}",
                )
        if self.is_rectified:
            return left, right
        (l1, l2), (r1, r2) = self._maps
        return (
            cv2.remap(left, l1, l2, cv2.INTER_LINEAR),  # type: ignore[return-value]
            cv2.remap(right, r1, r2, cv2.INTER_LINEAR),
        )

    def summary(self) -> dict[str, object]:
        """A short human-readable description (for ``info`` and ``run.json``)."""
        return {
            "image_size": f"{self.image_size[0]}x{self.image_size[1]}",
            "rectified_input": self.is_rectified,
            "distortion_model": self.distortion_model,
            "focal_px": round(self.focal_px, 3),
            "baseline_m": round(self.baseline_m, 5),
            "principal_point_px": [round(self.cx_px, 3), round(self.cy_px, 3)],
            "source": self.source,
        }


def _check_camera_matrix(source: str | Path, K: Array, name: str) -> None:
    """Raise :class:`CalibrationError` unless ``K`` is ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with fx, fy > 0."""
    if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1.0) > 1e-9 or np.any(K[1:, 0] != 0) or K[2, 1] != 0:
        raise CalibrationError(
            source, f"{name} is not a camera matrix [[fx,s,cx],[0,fy,cy],[0,0,1]] (fx, fy > 0)"
        )


def row_misalignment_px(
    left: NDArray[np.uint8], right: NDArray[np.uint8], max_features: int = 2000
) -> tuple[float, int]:
    """Median |y_left - y_right| of mutually-nearest ORB matches between two images, and the match count.

    A quick check of rectification quality, independent of the region front end: for a rectified pair it is
    well under a pixel; for a raw pair it is typically several pixels. Returns ``(nan, 0)`` with no matches.
    """
    orb = cv2.ORB_create(nfeatures=max_features)
    kl, dl = orb.detectAndCompute(left, None)
    kr, dr = orb.detectAndCompute(right, None)
    if dl is None or dr is None or len(kl) == 0 or len(kr) == 0:
        return math.nan, 0
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(dl, dr)
    good = [m for m in matches if m.distance < 40]
    if not good:
        return math.nan, 0
    dy = np.array([abs(kl[m.queryIdx].pt[1] - kr[m.trainIdx].pt[1]) for m in good])
    dx = np.array([kl[m.queryIdx].pt[0] - kr[m.trainIdx].pt[0] for m in good])
    # Keep geometrically plausible pairs (positive disparity, bounded vertical offset) before the median.
    keep = (dx > -2.0) & (dy < 40.0)
    if not np.any(keep):
        return math.nan, 0
    return float(np.median(dy[keep])), int(keep.sum())
