"""Stereo rig model: intrinsics, distortion, extrinsics, rectification, and the rig file formats.

The rig file is OpenCV FileStorage YAML with the names of OpenCV's ``stereo_calib`` sample (see
``calib/README.md``): ``M1, D1, M2, D2`` (left/right camera matrix and distortion), ``R, T`` (the right camera
from the left camera: ``p_right = R p_left + T``, T in metres), ``R1, R2, P1, P2, Q`` (rectification, written
for other tools; on reading they are recomputed from the calibration so they can never disagree with it),
``image_width``, ``image_height``, and ``distortion_model: equidistant`` for fisheye lenses (absent: OpenCV's
radial-tangential model).

Two lens models: OpenCV's radial-tangential (``cv2.stereoRectify``) and the equidistant fisheye model
(Kannala-Brandt ``k1..k4``, ``cv2.fisheye``; Kalibr's and TUM-VI's "equidistant"). Both cameras of a rig use
the same model.

Importers turn other calibration formats into a :class:`StereoRig`: EuRoC ``sensor.yaml`` pairs, KITTI odometry
``calib.txt`` and Kalibr ``camchain.yaml``; :func:`write_euroc_rig` writes a rig as a EuRoC ``sensor.yaml`` pair.
:func:`read_any_rig` reads any of these formats, detected from the path (a file's top-level keys, a folder's
contents). Every reader reports a problem as one :class:`~vision_submaps.core.errors.CalibrationError` naming the
file and the field.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from vision_submaps.core.errors import CalibrationError
from vision_submaps.core.formats import list_images
from vision_submaps.core.geometry import is_rotation, se3, se3_inverse

Array = NDArray[np.float64]

#: Lens models of :class:`StereoRig` (``distortion_model``).
DISTORTION_MODELS = ("radtan", "equidistant")
#: Names other formats give them (EuRoC/Kalibr ``distortion_model``, ROS ``plumb_bob``, ...).
_MODEL_NAMES = {
    "radtan": "radtan",
    "radial-tangential": "radtan",
    "plumb_bob": "radtan",
    "none": "radtan",
    "equidistant": "equidistant",
    "fisheye": "equidistant",
    "kannala-brandt": "equidistant",
    "kannala_brandt": "equidistant",
}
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


# ---------------------------------------------------------------------- rig YAML (OpenCV FileStorage)

_RIG_MATRICES = ("M1", "D1", "M2", "D2", "R", "T")


def write_rig(path: str | Path, rig: StereoRig) -> Path:
    """Write ``rig`` as OpenCV FileStorage YAML (``M1 D1 M2 D2 R T R1 R2 P1 P2 Q image_width image_height``, and
    ``distortion_model: equidistant`` for a fisheye rig)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.yaml")
    fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise CalibrationError(path, "cannot open for writing")
    try:
        fs.write("image_width", int(rig.image_size[0]))
        fs.write("image_height", int(rig.image_size[1]))
        fs.write("M1", rig.K_left)
        fs.write("D1", rig.dist_left.reshape(1, -1))
        fs.write("M2", rig.K_right)
        fs.write("D2", rig.dist_right.reshape(1, -1))
        fs.write("R", rig.R_right_left)
        fs.write("T", rig.t_right_left_m.reshape(3, 1))
        if rig.distortion_model != "radtan":  # OpenCV's own files have no such field: radtan
            fs.write("distortion_model", rig.distortion_model)
        rect = rig.rectification
        fs.write("R1", rect.R1)
        fs.write("R2", rect.R2)
        fs.write("P1", rect.P1)
        fs.write("P2", rect.P2)
        fs.write("Q", rect.Q)
    finally:
        fs.release()
    tmp.replace(path)
    return path


#: Expected shape of each calibration matrix of a rig file; None: a distortion vector (1xk or kx1).
_RIG_SHAPES: dict[str, tuple[int, ...] | None] = {
    "M1": (3, 3),
    "D1": None,
    "M2": (3, 3),
    "D2": None,
    "R": (3, 3),
    "T": (3,),
}
#: Numbers of distortion coefficients OpenCV's models use.
_DIST_SIZES = (4, 5, 8, 12, 14)

_NOT_A_MATRIX = "is not an OpenCV matrix (a !!opencv-matrix with rows, cols, dt and data)"
#: OpenCV assertion texts and what they mean for a matrix node of a rig file.
_CV_NODE_PROBLEMS = (
    ("!dt.empty()", "has no 'dt' entry (is the file truncated?)"),
    ("!data_node.empty()", "has no 'data' entry (is the file truncated?)"),
    ("nelems == m.total()", "has a different number of 'data' values than rows x cols"),
    ("plain sequences of numbers", "has non-numeric 'data' values"),
    ("isMap()", _NOT_A_MATRIX),
)


def _cv_message(exc: BaseException) -> str:
    """The informative part of an OpenCV error (``SystemError`` from the bindings wraps the ``cv2.error``)."""
    if isinstance(exc, SystemError) and isinstance(exc.__cause__ or exc.__context__, cv2.error):
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
    text = " ".join(str(exc).split())
    # "OpenCV(5.1.0) /path/file.cpp:128: error: (-215:Assertion failed) !dt.empty() in function 'read'"
    return re.sub(r"^OpenCV\([^)]*\)\s+\S+:\d+:\s+error:\s+", "", text) or type(exc).__name__


def _parse_problem(path: Path, exc: BaseException) -> str:
    """Why OpenCV could not parse ``path``: the line it stopped at, that line's text and OpenCV's reason."""
    message = _cv_message(exc)
    where = re.search(r"\((\d+)\): ([^']*)'?\s*$", message)
    if where is None:
        if "buf" in message or "open" in message:
            return "empty or not a text file: not an OpenCV FileStorage YAML file"
        return f"not an OpenCV FileStorage YAML file ({message})"
    line_no, reason = int(where.group(1)), where.group(2).strip().rstrip(".")
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        lines = []
    text = lines[line_no - 1].strip() if 0 < line_no <= len(lines) else ""
    key, sep, value = text.partition(":")
    if (
        sep
        and key.strip() in ("image_width", "image_height")
        and not re.fullmatch(r"[+-]?\d+", value.strip())
    ):
        return f"'{key.strip()}' is '{value.strip()}', not a whole number of pixels (line {line_no})"
    shown = f" ('{text}')" if text else ""
    return f"not valid OpenCV FileStorage YAML: the parser stopped at line {line_no}{shown}: {reason.lower()}"


def _read_matrix_node(fs: cv2.FileStorage, path: Path, name: str) -> Array:
    """One calibration matrix of a rig file, checked for shape and finite values."""
    try:
        node = fs.getNode(name)
        if node.empty():
            raise CalibrationError(path, f"missing matrix '{name}' (need {' '.join(_RIG_MATRICES)})")
        mat = node.mat()
    except (cv2.error, SystemError) as exc:
        text = _cv_message(exc)
        problem = next((p for key, p in _CV_NODE_PROBLEMS if key in text), f"cannot be read ({text})")
        raise CalibrationError(path, f"'{name}' {problem}") from None
    if mat is None:
        raise CalibrationError(path, f"'{name}' {_NOT_A_MATRIX}")
    value = np.asarray(mat, dtype=np.float64)
    shape = _RIG_SHAPES[name]
    if shape is None:
        if value.ndim != 2 or min(value.shape) != 1 or value.size not in _DIST_SIZES:
            raise CalibrationError(
                path,
                f"'{name}' is {'x'.join(map(str, value.shape))}; distortion is a 1xk vector with k in "
                f"{', '.join(map(str, _DIST_SIZES))}",
            )
        value = value.reshape(-1)
    elif shape == (3,):
        if value.size != 3 or min(value.shape) != 1:
            raise CalibrationError(path, f"'{name}' is {'x'.join(map(str, value.shape))}, expected 3x1")
        value = value.reshape(3)
    elif value.shape != shape:
        raise CalibrationError(
            path, f"'{name}' is {'x'.join(map(str, value.shape))}, expected {'x'.join(map(str, shape))}"
        )
    if not np.all(np.isfinite(value)):
        raise CalibrationError(path, f"'{name}' has non-finite values")
    return value


def _read_size_node(fs: cv2.FileStorage, path: Path, name: str) -> int:
    """``image_width`` or ``image_height`` of a rig file: a positive whole number of pixels."""
    try:
        node = fs.getNode(name)
        if node.empty():
            raise CalibrationError(path, f"missing number '{name}' (pixels)")
        if node.isInt() or node.isReal():
            value = float(node.real())
        else:
            shown = f"'{node.string()}'" if node.isString() else "not a number"
            raise CalibrationError(path, f"'{name}' is {shown}, not a whole number of pixels")
    except (cv2.error, SystemError) as exc:
        raise CalibrationError(path, f"'{name}' cannot be read ({_cv_message(exc)})") from None
    if not math.isfinite(value) or value != round(value) or value <= 0:
        raise CalibrationError(path, f"'{name}' is {value:g}, not a positive whole number of pixels")
    return int(value)


def _check_camera_matrix(source: str | Path, K: Array, name: str) -> None:
    """Raise :class:`CalibrationError` unless ``K`` is ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with fx, fy > 0."""
    if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1.0) > 1e-9 or np.any(K[1:, 0] != 0) or K[2, 1] != 0:
        raise CalibrationError(
            source, f"{name} is not a camera matrix [[fx,s,cx],[0,fy,cy],[0,0,1]] (fx, fy > 0)"
        )


def read_rig(path: str | Path) -> StereoRig:
    """Read a rig written by :func:`write_rig` (or by OpenCV's stereo_calib sample with sizes added).

    Every problem is reported as one :class:`CalibrationError` naming the file and the field: a file OpenCV
    cannot parse (with the line), a missing or truncated matrix, a matrix of the wrong shape (``M1``, ``M2``,
    ``R`` 3x3, ``T`` 3x1, ``D1``/``D2`` 1xk with k in 4, 5, 8, 12, 14), non-finite values, or an image size
    that is not a positive whole number.

    Raises:
        CalibrationError: the file is missing, not FileStorage YAML, lacks a field, or holds bad values.
    """
    path = Path(path)
    if path.is_dir():
        raise CalibrationError(path, "is a folder, not a rig file")
    if not path.is_file():
        raise CalibrationError(path, "rig file not found")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        raise CalibrationError(path, _parse_problem(path, exc)) from None
    if not fs.isOpened():
        raise CalibrationError(path, "not an OpenCV FileStorage YAML file")
    try:
        if not fs.root().isMap():
            raise CalibrationError(
                path, "not a rig file: the top level is not a mapping of named fields (M1, ...)"
            )
        values = {name: _read_matrix_node(fs, path, name) for name in _RIG_MATRICES}
        width, height = (_read_size_node(fs, path, name) for name in ("image_width", "image_height"))
        node = fs.getNode("distortion_model")
        model = "radtan" if node.empty() else str(node.string() if node.isString() else "")
    finally:
        fs.release()
    if model not in DISTORTION_MODELS:
        raise CalibrationError(
            path, f"'distortion_model' is {model!r}; expected one of {', '.join(DISTORTION_MODELS)}"
        )
    _check_camera_matrix(path, values["M1"], "'M1'")
    _check_camera_matrix(path, values["M2"], "'M2'")
    return StereoRig(
        values["M1"],
        values["D1"],
        values["M2"],
        values["D2"],
        values["R"],
        values["T"],
        (width, height),
        source=str(path),
        distortion_model=model,
    )


# ---------------------------------------------------------------------- importers


def _load_yaml(path: Path) -> dict[str, object]:
    """A YAML mapping read with PyYAML (EuRoC's ``%YAML:1.0`` directive dropped); one-line errors."""
    if path.is_dir():
        raise CalibrationError(path, "is a folder, not a calibration file")
    if not path.is_file():
        raise CalibrationError(path, "file not found")
    text = path.read_text(errors="replace")
    # EuRoC files start with OpenCV's "%YAML:1.0" directive, which PyYAML does not accept.
    text = "\n".join("" if line.startswith("%YAML") else line for line in text.splitlines())
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise CalibrationError(path, f"not valid YAML{where} ({problem})") from None
    if not isinstance(data, dict):
        raise CalibrationError(path, "expected a YAML mapping of calibration fields")
    return data


def _matrix(path: Path, value: object, shape: tuple[int, int], name: str) -> Array:
    """A finite float64 matrix of ``shape`` from a YAML value (a list, nested lists or ``{data: [...]}``)."""
    if isinstance(value, dict) and "data" in value:
        value = value["data"]
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(path, f"'{name}' is not a list of numbers ({str(value)[:40]!r})") from None
    if arr.size != shape[0] * shape[1]:
        raise CalibrationError(path, f"'{name}' has {arr.size} values, expected {shape[0]}x{shape[1]}")
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(path, f"'{name}' has non-finite values")
    return arr.reshape(shape)


def _transform(path: Path, value: object, name: str) -> Array:
    """A 4x4 rigid transform (rotation block and last row [0, 0, 0, 1] checked)."""
    T = _matrix(path, value, (4, 4), name)
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9) or not is_rotation(T[:3, :3], tol=1e-4):
        raise CalibrationError(path, f"'{name}' is not a rigid transform (rotation block, last row 0 0 0 1)")
    return T


def _pinhole(path: Path, intrinsics: object, name: str = "intrinsics") -> Array:
    """The camera matrix of pinhole intrinsics ``[fu, fv, cu, cv]`` (pixels; fu, fv > 0)."""
    fu, fv, cu, cv_ = _matrix(path, intrinsics, (1, 4), name).ravel()
    if fu <= 0 or fv <= 0:
        raise CalibrationError(path, f"'{name}' has focal lengths {fu:g}, {fv:g}; they must be > 0")
    return np.array([[fu, 0.0, cu], [0.0, fv, cv_], [0.0, 0.0, 1.0]])


def _resolution(path: Path, value: object, name: str = "resolution") -> tuple[int, int]:
    """Image size ``[width, height]``: two positive whole numbers of pixels."""
    res = _matrix(path, value, (1, 2), name).ravel()
    if np.any(res <= 0) or np.any(res != np.round(res)):
        raise CalibrationError(path, f"'{name}' is {res.tolist()}, not two positive whole numbers of pixels")
    return int(res[0]), int(res[1])


def _distortion(
    path: Path, model: object, coeffs: object, name: str = "distortion_coefficients"
) -> tuple[str, Array]:
    """The lens model and its coefficients: radial-tangential ``k1 k2 p1 p2 [k3]`` (none: an ideal lens, 4
    zeros) or equidistant (fisheye) ``k1 k2 k3 k4``.

    Returns:
        (model, coefficients): the model as :data:`DISTORTION_MODELS` names it.
    """
    given = str(model or "radtan").lower()
    if given not in _MODEL_NAMES:
        raise CalibrationError(
            path, f"distortion model '{given}' is not supported (radial-tangential or equidistant)"
        )
    kind = _MODEL_NAMES[given]
    try:
        arr = np.asarray(coeffs if coeffs is not None else [], dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise CalibrationError(path, f"'{name}' is not a list of numbers ({str(coeffs)[:40]!r})") from None
    label, sizes, need = _MODEL_FILE_FORMS[kind]
    if arr.size not in sizes:
        raise CalibrationError(path, f"{label} distortion needs {need}, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(path, f"'{name}' has non-finite values")
    return kind, (arr if arr.size else np.zeros(4))


def _one_model(path: Path, models: Sequence[str]) -> str:
    """The rig's lens model: both cameras must have the same one."""
    if len(set(models)) != 1:
        raise CalibrationError(
            path,
            f"the cameras have different lens models ({' and '.join(models)}); one model for both is needed",
        )
    return models[0]


def read_euroc_rig(cam0_yaml: str | Path, cam1_yaml: str | Path) -> StereoRig:
    """Import a rig from the two EuRoC/ASL ``sensor.yaml`` files (left = cam0, right = cam1).

    ``T_BS`` is body-from-sensor; the right-from-left transform is ``T_BS1^-1 T_BS0``.
    """
    p0, p1 = Path(cam0_yaml), Path(cam1_yaml)
    cams = []
    for p in (p0, p1):
        d = _load_yaml(p)
        for key in ("T_BS", "intrinsics", "resolution"):
            if key not in d:
                raise CalibrationError(p, f"missing '{key}' (not a EuRoC camera sensor.yaml?)")
        if str(d.get("camera_model", "pinhole")).lower() != "pinhole":
            raise CalibrationError(
                p, f"camera model '{d.get('camera_model')}' is not supported (pinhole only)"
            )
        cams.append(
            (
                _transform(p, d["T_BS"], "T_BS"),
                _pinhole(p, d["intrinsics"]),
                _distortion(p, d.get("distortion_model"), d.get("distortion_coefficients")),
                _resolution(p, d["resolution"]),
            )
        )
    if cams[0][3] != cams[1][3]:
        raise CalibrationError(
            p1, "resolution {}x{} differs from cam0's {}x{}".format(*cams[1][3], *cams[0][3])
        )
    model = _one_model(p1, [cams[0][2][0], cams[1][2][0]])
    T_right_left = se3_inverse(cams[1][0]) @ cams[0][0]
    return StereoRig(
        cams[0][1],
        cams[0][2][1],
        cams[1][1],
        cams[1][2][1],
        T_right_left[:3, :3],
        T_right_left[:3, 3],
        cams[0][3],
        source=str(p0.parent.parent),
        distortion_model=model,
    )


def _yaml_list(values: Array | list[float], per_line: int = 0, indent: int = 0) -> str:
    """A flow-style YAML list of floats printed with 17 significant digits (exact float64 round trip)."""
    items = [repr(float(v)) for v in np.asarray(values, dtype=np.float64).ravel()]
    if not per_line:
        return "[" + ", ".join(items) + "]"
    lines = [", ".join(items[k : k + per_line]) for k in range(0, len(items), per_line)]
    return "[" + (",\n" + " " * indent).join(lines) + "]"


def _euroc_sensor_yaml(
    path: Path,
    K: Array,
    dist: Array,
    image_size: tuple[int, int],
    T_body_cam: Array,
    rate_hz: float | None,
    comment: str,
    model: str = "radtan",
) -> str:
    """The text of one EuRoC/ASL camera ``sensor.yaml`` (pinhole; radial-tangential or equidistant), for
    ``path``."""
    if abs(K[0, 1]) > 1e-12:
        raise CalibrationError(path, f"skew {K[0, 1]} cannot be written as EuRoC intrinsics")
    _, d = _distortion(path, model, dist)
    lines = [
        "%YAML:1.0",
        "# General sensor definitions.",
        "sensor_type: camera",
        f"comment: {yaml.safe_dump(comment, default_style=chr(34)).strip()}",
        "",
        "# Sensor extrinsics wrt. the body-frame.",
        "T_BS:",
        "  cols: 4",
        "  rows: 4",
        f"  data: {_yaml_list(T_body_cam, per_line=4, indent=9)}",
        "",
        "# Camera specific definitions.",
    ]
    if rate_hz is not None and math.isfinite(rate_hz):
        lines.append(f"rate_hz: {float(f'{rate_hz:.10g}')!r}")  # 20.0, not a rate from timestamps' rounding
    lines += [
        f"resolution: [{int(image_size[0])}, {int(image_size[1])}]",
        "camera_model: pinhole",
        f"intrinsics: {_yaml_list([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])} # fu, fv, cu, cv",
        f"distortion_model: {_MODEL_FILE_FORMS[model][0]}",
        f"distortion_coefficients: {_yaml_list(d)}",
    ]
    return "\n".join(lines) + "\n"


def write_euroc_rig(
    cam0_yaml: str | Path, cam1_yaml: str | Path, rig: StereoRig, rate_hz: float | None = None
) -> tuple[Path, Path]:
    """Write ``rig`` as the two EuRoC/ASL ``sensor.yaml`` files that :func:`read_euroc_rig` reads back.

    The body frame is the left camera: cam0's ``T_BS`` is the identity and cam1's is the right camera's pose
    in the left camera frame, ``T_left_right = (T_right_left)^-1``. Values are printed with 17 significant
    digits, so the rig reads back exactly.

    Args:
        cam0_yaml: the left camera's file (``mav0/cam0/sensor.yaml``).
        cam1_yaml: the right camera's file (``mav0/cam1/sensor.yaml``).
        rig: the rig; pinhole cameras without skew, radial-tangential distortion (4 or 5 coefficients, or
            none for an ideal camera, written as 4 zeros) or equidistant (4 coefficients).
        rate_hz: frame rate written as ``rate_hz`` (omitted when None or not finite).

    Returns:
        The two paths.

    Raises:
        CalibrationError: a camera matrix has skew or a distortion does not have 4 or 5 coefficients (the
            message names the file).
    """
    T_right_left = se3(rig.R_right_left, rig.t_right_left_m)
    paths = (Path(cam0_yaml), Path(cam1_yaml))
    texts = [
        _euroc_sensor_yaml(
            paths[0],
            rig.K_left,
            rig.dist_left,
            rig.image_size,
            np.eye(4),
            rate_hz,
            "left camera",
            rig.distortion_model,
        ),
        _euroc_sensor_yaml(
            paths[1],
            rig.K_right,
            rig.dist_right,
            rig.image_size,
            se3_inverse(T_right_left),
            rate_hz,
            "right camera",
            rig.distortion_model,
        ),
    ]
    for p, text in zip(paths, texts, strict=True):
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return paths


def read_kitti_rig(calib_txt: str | Path, image_size: tuple[int, int]) -> StereoRig:
    """Import the rectified rig of a KITTI odometry ``calib.txt`` (``P0`` left, ``P1`` right, grey cameras).

    Args:
        calib_txt: the calibration file.
        image_size: (width, height) of the images (KITTI sequences differ slightly in size).
    """
    path = Path(calib_txt)
    if path.is_dir():
        raise CalibrationError(path, "is a folder, not a KITTI calib.txt")
    if not path.is_file():
        raise CalibrationError(path, "file not found")
    P: dict[str, Array] = {}
    for line_no, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        key, sep, rest = line.partition(":")
        key = key.strip()
        if not sep or key not in ("P0", "P1"):
            continue  # P2, P3, Tr and anything else are not needed for the grey stereo pair
        try:
            vals = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise CalibrationError(path, f"row '{key}' (line {line_no}) is not a list of numbers") from None
        if vals.size != 12:
            raise CalibrationError(path, f"{key} has {vals.size} values, expected 12 (3x4)")
        if not np.all(np.isfinite(vals)):
            raise CalibrationError(path, f"{key} has non-finite values")
        P[key] = vals.reshape(3, 4)
    if "P0" not in P or "P1" not in P:
        raise CalibrationError(path, "needs rows P0 and P1 (not a KITTI odometry calib.txt?)")
    f = P["P0"][0, 0]
    if not f > 0:
        raise CalibrationError(path, f"P0 has focal length {f:g}; it must be > 0")
    if not np.allclose(P["P0"][:, :3], P["P1"][:, :3]):
        raise CalibrationError(path, "P0 and P1 have different intrinsics: not a rectified KITTI rig")
    baseline = -(P["P1"][0, 3] - P["P0"][0, 3]) / f
    return StereoRig.rectified(
        image_size[0], image_size[1], f, baseline, P["P0"][0, 2], P["P0"][1, 2], source=str(path)
    )


def read_kalibr_rig(camchain_yaml: str | Path) -> StereoRig:
    """Import a stereo rig from a Kalibr ``camchain.yaml`` (``cam0`` left, ``cam1`` right; pinhole cameras with
    radtan or equidistant distortion).

    ``cam1.T_cn_cnm1`` is the transform from cam0 to cam1, i.e. right-from-left.
    """
    path = Path(camchain_yaml)
    d = _load_yaml(path)
    if "cam0" not in d or "cam1" not in d:
        raise CalibrationError(path, "needs entries cam0 and cam1 (not a Kalibr camchain?)")
    cams = []
    entries: dict[str, dict[str, object]] = {}
    for name in ("cam0", "cam1"):
        c = d[name]
        if not isinstance(c, dict) or "intrinsics" not in c or "resolution" not in c:
            raise CalibrationError(path, f"{name} needs 'intrinsics' and 'resolution'")
        entries[name] = c
        if str(c.get("camera_model", "pinhole")).lower() != "pinhole":
            raise CalibrationError(
                path, f"{name}: camera model '{c.get('camera_model')}' is not supported (pinhole only)"
            )
        cams.append(
            (
                _pinhole(path, c["intrinsics"], f"{name}.intrinsics"),
                _distortion(
                    path, c.get("distortion_model"), c.get("distortion_coeffs"), f"{name}.distortion_coeffs"
                ),
                _resolution(path, c["resolution"], f"{name}.resolution"),
            )
        )
    if cams[0][2] != cams[1][2]:
        raise CalibrationError(
            path, "cam1.resolution {}x{} differs from cam0's {}x{}".format(*cams[1][2], *cams[0][2])
        )
    cam1 = entries["cam1"]
    if "T_cn_cnm1" not in cam1:
        raise CalibrationError(path, "cam1 needs 'T_cn_cnm1' (cam1 from cam0)")
    T = _transform(path, cam1["T_cn_cnm1"], "cam1.T_cn_cnm1")
    return StereoRig(
        cams[0][0],
        cams[0][1][1],
        cams[1][0],
        cams[1][1][1],
        T[:3, :3],
        T[:3, 3],
        cams[0][2],
        source=str(path),
        distortion_model=_one_model(path, [cams[0][1][0], cams[1][1][0]]),
    )


#: What :func:`read_any_rig` accepts, for help texts and error messages.
RIG_FORMATS = (
    "a rig YAML (OpenCV FileStorage with M1 D1 M2 D2 R T), a EuRoC mav0 folder (or the folder holding it, "
    "or its cam0/sensor.yaml), a Kalibr camchain.yaml (cam0, cam1), a KITTI odometry calib.txt (P0, P1) "
    "or its sequence folder, or a project sequence folder (its rig.yaml)"
)

#: Top-level keys that mark a file as a project rig file (OpenCV FileStorage).
_RIG_FILE_KEYS = frozenset({"M1", "M2", "D1", "D2", "image_width", "image_height"})


def _top_level_keys(path: Path) -> set[str]:
    """Keys at the top of a YAML, FileStorage XML/JSON or KITTI ``key: values`` file (first 1 MB)."""
    try:
        with path.open("rb") as fh:
            text = fh.read(1 << 20).decode("utf-8", errors="replace")
    except OSError as exc:
        raise CalibrationError(path, f"cannot be read ({exc.strerror or exc})") from None
    keys = set(re.findall(r"^([A-Za-z_][\w.-]*)\s*:", text, flags=re.MULTILINE))  # YAML, KITTI rows
    keys |= set(re.findall(r'^\s*"([A-Za-z_]\w*)"\s*:', text, flags=re.MULTILINE))  # FileStorage JSON
    keys |= set(re.findall(r"<([A-Za-z_]\w*)[\s>]", text))  # FileStorage XML
    return keys


def _euroc_pair(mav0: Path) -> tuple[Path, Path] | None:
    """The two camera files of a EuRoC ``mav0`` folder, or None when it has no ``cam0/sensor.yaml``."""
    cam0, cam1 = mav0 / "cam0" / "sensor.yaml", mav0 / "cam1" / "sensor.yaml"
    if not cam0.is_file():
        return None
    if not cam1.is_file():
        raise CalibrationError(cam1, "not found: a stereo EuRoC recording needs cam0 and cam1")
    return cam0, cam1


def _first_image_size(folder: Path) -> tuple[int, int] | None:
    """(width, height) of the first image (in name order) of ``folder``, or None when there is none."""
    if not folder.is_dir():
        return None
    for image in list_images(folder):
        img = cv2.imread(str(image), cv2.IMREAD_UNCHANGED)
        if img is not None and img.size:
            return int(img.shape[1]), int(img.shape[0])
    return None


def _read_kitti_any(calib_txt: Path, image_size: tuple[int, int] | None) -> StereoRig:
    """A KITTI ``calib.txt``; without ``image_size`` the size of the first ``image_0`` image next to it."""
    size = image_size if image_size is not None else _first_image_size(calib_txt.parent / "image_0")
    if size is None:
        raise CalibrationError(
            calib_txt, "a KITTI calib.txt has no image size and no image_0/ images were found next to it"
        )
    return read_kitti_rig(calib_txt, size)


def read_any_rig(path: str | Path, image_size: tuple[int, int] | None = None) -> StereoRig:
    """Read a stereo rig in any format this module knows, detected from the path (see :data:`RIG_FORMATS`).

    A folder is, in this order: a EuRoC ``mav0`` folder (``cam0/sensor.yaml`` and ``cam1/sensor.yaml``) or a
    folder holding one (:func:`read_euroc_rig`); a project sequence folder (``sequence.yaml`` naming its rig
    file, default ``rig.yaml``) or any folder with a ``rig.yaml`` (:func:`read_rig`); a KITTI odometry
    sequence folder with ``calib.txt`` (:func:`read_kitti_rig`). A file is recognised by its top-level keys:
    ``M1``/``D1``/``image_width``... (a rig file, :func:`read_rig`), ``cam0`` and ``cam1`` (a Kalibr
    camchain, :func:`read_kalibr_rig`), ``T_BS`` (one EuRoC camera's ``sensor.yaml``: the pair of its
    ``mav0`` folder is read), ``P0`` and ``P1`` (a KITTI ``calib.txt``).

    Args:
        path: the rig file or folder.
        image_size: (width, height) of the images, pixels. Only a KITTI ``calib.txt`` needs it (it has no
            image size); when None it is taken from the first image in ``image_0/`` next to the file.

    Returns:
        The rig (raw, or already rectified for KITTI and rectified project sequences).

    Raises:
        CalibrationError: the path does not exist, is of no known format (the message lists the accepted
            ones), or the file found is malformed.
    """
    path = Path(path)
    if not path.exists():
        raise CalibrationError(path, f"not found; a rig is {RIG_FORMATS}")
    if path.is_dir():
        # mav0 itself, the sequence folder holding it, or one of its camera folders (cam0/, cam1/).
        in_cam = path.name in ("cam0", "cam1") and (path / "sensor.yaml").is_file()
        for mav0 in (path.parent,) if in_cam else (path, path / "mav0"):
            pair = _euroc_pair(mav0)
            if pair is not None:
                return read_euroc_rig(*pair)
        if (path / "sequence.yaml").is_file():
            name = _load_yaml(path / "sequence.yaml").get("rig", "rig.yaml")
            return read_rig(path / str(name))
        if (path / "rig.yaml").is_file():
            return read_rig(path / "rig.yaml")
        if (path / "calib.txt").is_file():
            return _read_kitti_any(path / "calib.txt", image_size)
        raise CalibrationError(path, f"folder holds no rig; a rig is {RIG_FORMATS}")
    keys = _top_level_keys(path)
    if keys & _RIG_FILE_KEYS:
        return read_rig(path)
    if {"cam0", "cam1"} <= keys:
        return read_kalibr_rig(path)
    if "T_BS" in keys:
        pair = _euroc_pair(path.parent.parent) if path.parent.name in ("cam0", "cam1") else None
        if pair is None:
            raise CalibrationError(
                path,
                "is one EuRoC camera's sensor.yaml; give the mav0 folder holding cam0/sensor.yaml and "
                "cam1/sensor.yaml",
            )
        return read_euroc_rig(*pair)
    if {"P0", "P1"} <= keys:
        return _read_kitti_any(path, image_size)
    raise CalibrationError(path, f"not a rig file of a known format; a rig is {RIG_FORMATS}")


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
