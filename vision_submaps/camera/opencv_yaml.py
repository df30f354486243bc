"""The project's rig file: OpenCV FileStorage YAML, written by :func:`write_rig` and read by :func:`read_rig`.

The rig file uses the names of OpenCV's ``stereo_calib`` sample (see ``calib/README.md``): ``M1, D1, M2, D2``
(left/right camera matrix and distortion), ``R, T`` (the right camera from the left camera:
``p_right = R p_left + T``, T in metres), ``R1, R2, P1, P2, Q`` (rectification, written for other tools; on
reading they are recomputed from the calibration so they can never disagree with it), ``image_width``,
``image_height``, and ``distortion_model: equidistant`` for fisheye lenses (absent: OpenCV's radial-tangential
model). Every problem of a file is reported as one :class:`~vision_submaps.core.errors.CalibrationError`
naming the file and the field, never as OpenCV's own error text.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.rig import DISTORTION_MODELS, StereoRig, _check_camera_matrix
from vision_submaps.core.errors import CalibrationError

Array = NDArray[np.float64]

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
