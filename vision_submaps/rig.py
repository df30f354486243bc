"""Stereo rig model: intrinsics, distortion, extrinsics, rectification, and the rig file formats.

The rig file is OpenCV FileStorage YAML with the names of OpenCV's ``stereo_calib`` sample (see
``calib/README.md``): ``M1, D1, M2, D2`` (left/right camera matrix and distortion), ``R, T`` (the right camera
from the left camera: ``p_right = R p_left + T``, T in metres), ``R1, R2, P1, P2, Q`` (rectification, written
for other tools; on reading they are recomputed from the calibration so they can never disagree with it),
``image_width``, ``image_height``.

Importers turn other calibration formats into a :class:`StereoRig`: EuRoC ``sensor.yaml`` pairs, KITTI odometry
``calib.txt`` and Kalibr ``camchain.yaml``; :func:`write_euroc_rig` writes a rig as a EuRoC ``sensor.yaml`` pair.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from .errors import CalibrationError
from .geometry import is_rotation, se3, se3_inverse

Array = NDArray[np.float64]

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
    """

    K_left: Array
    dist_left: Array
    K_right: Array
    dist_right: Array
    R_right_left: Array
    t_right_left_m: Array
    image_size: tuple[int, int]
    source: str = field(default="<rig>", compare=False)

    def __post_init__(self) -> None:
        def fix(name: str, shape: tuple[int, ...] | None) -> None:
            value = np.asarray(getattr(self, name), dtype=np.float64)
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

        for name, shape in (
            ("K_left", (3, 3)),
            ("K_right", (3, 3)),
            ("dist_left", None),
            ("dist_right", None),
            ("R_right_left", (3, 3)),
            ("t_right_left_m", (3,)),
        ):
            fix(name, shape)
        width, height = (int(v) for v in self.image_size)
        if width <= 0 or height <= 0:
            raise CalibrationError(self.source, f"image size {width}x{height} is not positive")
        object.__setattr__(self, "image_size", (width, height))
        for name in ("K_left", "K_right"):
            K = getattr(self, name)
            if (
                K[0, 0] <= 0
                or K[1, 1] <= 0
                or abs(K[2, 2] - 1.0) > 1e-9
                or np.any(K[1:, 0] != 0)
                or K[2, 1] != 0
            ):
                raise CalibrationError(
                    self.source, f"{name} is not a camera matrix [[fx,s,cx],[0,fy,cy],[0,0,1]]"
                )
        if not is_rotation(self.R_right_left, tol=1e-4):
            raise CalibrationError(self.source, "R (right-from-left rotation) is not a rotation matrix")
        if np.linalg.norm(self.t_right_left_m) < 1e-6:
            raise CalibrationError(
                self.source, "T (right-from-left translation) is zero: the baseline must be > 0"
            )

    def allclose(self, other: StereoRig, atol: float = 1e-9) -> bool:
        """True when both rigs have the same image size and numerically equal calibration (within ``atol``)."""
        if self.image_size != other.image_size:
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
        """True when the images are already rectified: no distortion, parallel axes, equal K, horizontal baseline."""
        t = self.t_right_left_m
        return bool(
            np.all(np.abs(self.dist_left) < 1e-12)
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
        R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
            self.K_left,
            self.dist_left,
            self.K_right,
            self.dist_right,
            self.image_size,
            self.R_right_left,
            self.t_right_left_m.reshape(3, 1),
            flags=cv2.CALIB_ZERO_DISPARITY,
            alpha=0.0,
        )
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
        left = cv2.initUndistortRectifyMap(
            self.K_left, self.dist_left, rect.R1, rect.P1, self.image_size, cv2.CV_16SC2
        )
        right = cv2.initUndistortRectifyMap(
            self.K_right, self.dist_right, rect.R2, rect.P2, self.image_size, cv2.CV_16SC2
        )
        return (left[0], left[1]), (right[0], right[1])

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
            "focal_px": round(self.focal_px, 3),
            "baseline_m": round(self.baseline_m, 5),
            "principal_point_px": [round(self.cx_px, 3), round(self.cy_px, 3)],
            "source": self.source,
        }


# ---------------------------------------------------------------------- rig YAML (OpenCV FileStorage)

_RIG_MATRICES = ("M1", "D1", "M2", "D2", "R", "T")


def write_rig(path: str | Path, rig: StereoRig) -> Path:
    """Write ``rig`` as OpenCV FileStorage YAML (``M1 D1 M2 D2 R T R1 R2 P1 P2 Q image_width image_height``)."""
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


def read_rig(path: str | Path) -> StereoRig:
    """Read a rig written by :func:`write_rig` (or by OpenCV's stereo_calib sample with sizes added).

    Raises:
        CalibrationError: the file is missing, not FileStorage YAML, lacks a field, or holds bad values.
    """
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(path, "rig file not found")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        detail = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise CalibrationError(path, f"not an OpenCV FileStorage YAML file ({detail})") from None
    if not fs.isOpened():
        raise CalibrationError(path, "not an OpenCV FileStorage YAML file")
    try:
        values: dict[str, Array] = {}
        for name in _RIG_MATRICES:
            node = fs.getNode(name)
            mat = node.mat() if not node.empty() else None
            if mat is None:
                raise CalibrationError(path, f"missing matrix '{name}' (need {' '.join(_RIG_MATRICES)})")
            values[name] = np.asarray(mat, dtype=np.float64)
        sizes = []
        for name in ("image_width", "image_height"):
            node = fs.getNode(name)
            if node.empty() or not node.isReal() and not node.isInt():
                raise CalibrationError(path, f"missing number '{name}'")
            sizes.append(int(node.real()))
    finally:
        fs.release()
    return StereoRig(
        values["M1"],
        values["D1"],
        values["M2"],
        values["D2"],
        values["R"],
        values["T"],
        (sizes[0], sizes[1]),
        source=str(path),
    )


# ---------------------------------------------------------------------- importers


def _load_yaml(path: Path) -> dict[str, object]:
    if not path.is_file():
        raise CalibrationError(path, "file not found")
    text = path.read_text(errors="replace")
    # EuRoC files start with OpenCV's "%YAML:1.0" directive, which PyYAML does not accept.
    text = "\n".join(line for line in text.splitlines() if not line.startswith("%YAML"))
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CalibrationError(path, f"not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise CalibrationError(path, "expected a YAML mapping")
    return data


def _matrix(path: Path, value: object, shape: tuple[int, int], name: str) -> Array:
    if isinstance(value, dict) and "data" in value:
        value = value["data"]
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(path, f"'{name}' is not numeric") from None
    if arr.size != shape[0] * shape[1]:
        raise CalibrationError(path, f"'{name}' has {arr.size} values, expected {shape[0]}x{shape[1]}")
    return arr.reshape(shape)


def _pinhole(path: Path, intrinsics: object, name: str = "intrinsics") -> Array:
    vals = _matrix(path, intrinsics, (1, 4), name).ravel()
    fu, fv, cu, cv_ = vals
    return np.array([[fu, 0.0, cu], [0.0, fv, cv_], [0.0, 0.0, 1.0]])


def _distortion(path: Path, model: object, coeffs: object) -> Array:
    model = str(model or "radtan").lower()
    if model not in ("radtan", "radial-tangential", "plumb_bob", "none"):
        raise CalibrationError(path, f"distortion model '{model}' is not supported (radial-tangential only)")
    arr = np.asarray(coeffs if coeffs is not None else [], dtype=np.float64).ravel()
    if arr.size not in (0, 4, 5):
        raise CalibrationError(
            path, f"radial-tangential distortion needs 4 or 5 coefficients, got {arr.size}"
        )
    return arr if arr.size else np.zeros(4)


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
                raise CalibrationError(p, f"missing '{key}'")
        if str(d.get("camera_model", "pinhole")).lower() != "pinhole":
            raise CalibrationError(
                p, f"camera model '{d.get('camera_model')}' is not supported (pinhole only)"
            )
        T_BS = _matrix(p, d["T_BS"], (4, 4), "T_BS")
        res = _matrix(p, d["resolution"], (1, 2), "resolution").ravel()
        cams.append(
            (
                T_BS,
                _pinhole(p, d["intrinsics"]),
                _distortion(p, d.get("distortion_model"), d.get("distortion_coefficients")),
                res,
            )
        )
    if not np.array_equal(cams[0][3], cams[1][3]):
        raise CalibrationError(p1, f"resolution {cams[1][3]} differs from cam0's {cams[0][3]}")
    T_right_left = se3_inverse(cams[1][0]) @ cams[0][0]
    return StereoRig(
        cams[0][1],
        cams[0][2],
        cams[1][1],
        cams[1][2],
        T_right_left[:3, :3],
        T_right_left[:3, 3],
        (int(cams[0][3][0]), int(cams[0][3][1])),
        source=str(p0.parent.parent),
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
) -> str:
    """The text of one EuRoC/ASL camera ``sensor.yaml`` (pinhole, radial-tangential), for ``path``."""
    if abs(K[0, 1]) > 1e-12:
        raise CalibrationError(path, f"skew {K[0, 1]} cannot be written as EuRoC intrinsics")
    d = _distortion(path, "radial-tangential", dist)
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
        lines.append(f"rate_hz: {float(rate_hz)!r}")
    lines += [
        f"resolution: [{int(image_size[0])}, {int(image_size[1])}]",
        "camera_model: pinhole",
        f"intrinsics: {_yaml_list([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])} # fu, fv, cu, cv",
        "distortion_model: radial-tangential",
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
            none for an ideal camera, written as 4 zeros).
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
            paths[0], rig.K_left, rig.dist_left, rig.image_size, np.eye(4), rate_hz, "left camera"
        ),
        _euroc_sensor_yaml(
            paths[1],
            rig.K_right,
            rig.dist_right,
            rig.image_size,
            se3_inverse(T_right_left),
            rate_hz,
            "right camera",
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
    if not path.is_file():
        raise CalibrationError(path, "file not found")
    P: dict[str, Array] = {}
    for line in path.read_text(errors="replace").splitlines():
        if ":" not in line:
            continue
        key, _, rest = line.partition(":")
        try:
            vals = np.array([float(v) for v in rest.split()])
        except ValueError:
            raise CalibrationError(path, f"row '{key.strip()}' is not numeric") from None
        if key.strip() in ("P0", "P1"):
            if vals.size != 12:
                raise CalibrationError(path, f"{key.strip()} has {vals.size} values, expected 12 (3x4)")
            P[key.strip()] = vals.reshape(3, 4)
    if "P0" not in P or "P1" not in P:
        raise CalibrationError(path, "needs rows P0 and P1")
    f = P["P0"][0, 0]
    if not np.allclose(P["P0"][:, :3], P["P1"][:, :3]):
        raise CalibrationError(path, "P0 and P1 have different intrinsics: not a rectified KITTI rig")
    baseline = -(P["P1"][0, 3] - P["P0"][0, 3]) / f
    return StereoRig.rectified(
        image_size[0], image_size[1], f, baseline, P["P0"][0, 2], P["P0"][1, 2], source=str(path)
    )


def read_kalibr_rig(camchain_yaml: str | Path) -> StereoRig:
    """Import a stereo rig from a Kalibr ``camchain.yaml`` (``cam0`` left, ``cam1`` right, pinhole-radtan).

    ``cam1.T_cn_cnm1`` is the transform from cam0 to cam1, i.e. right-from-left.
    """
    path = Path(camchain_yaml)
    d = _load_yaml(path)
    if "cam0" not in d or "cam1" not in d:
        raise CalibrationError(path, "needs entries cam0 and cam1")
    cams = []
    for name in ("cam0", "cam1"):
        c = d[name]
        if not isinstance(c, dict) or "intrinsics" not in c or "resolution" not in c:
            raise CalibrationError(path, f"{name} needs 'intrinsics' and 'resolution'")
        if str(c.get("camera_model", "pinhole")).lower() != "pinhole":
            raise CalibrationError(
                path, f"{name}: camera model '{c.get('camera_model')}' is not supported (pinhole only)"
            )
        res = _matrix(path, c["resolution"], (1, 2), f"{name}.resolution").ravel()
        cams.append(
            (
                _pinhole(path, c["intrinsics"], f"{name}.intrinsics"),
                _distortion(path, c.get("distortion_model"), c.get("distortion_coeffs")),
                res,
            )
        )
    if "T_cn_cnm1" not in d["cam1"]:  # type: ignore[operator]
        raise CalibrationError(path, "cam1 needs 'T_cn_cnm1' (cam1 from cam0)")
    T = _matrix(path, d["cam1"]["T_cn_cnm1"], (4, 4), "cam1.T_cn_cnm1")  # type: ignore[index]
    return StereoRig(
        cams[0][0],
        cams[0][1],
        cams[1][0],
        cams[1][1],
        T[:3, :3],
        T[:3, 3],
        (int(cams[0][2][0]), int(cams[0][2][1])),
        source=str(path),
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
