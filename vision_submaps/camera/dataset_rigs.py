"""Importers of other datasets' calibration formats into a :class:`~vision_submaps.camera.rig.StereoRig`.

EuRoC/ASL ``sensor.yaml`` pairs (:func:`read_euroc_rig`; :func:`write_euroc_rig` writes a rig as one), KITTI
odometry ``calib.txt`` (:func:`read_kitti_rig`) and Kalibr ``camchain.yaml`` (:func:`read_kalibr_rig`). EuRoC
and Kalibr files are YAML, read by the shared field parsers at the top of this module. Every reader reports a
problem as one :class:`~vision_submaps.core.errors.CalibrationError` naming the file and the field.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from vision_submaps.camera.rig import _MODEL_FILE_FORMS, StereoRig
from vision_submaps.core.errors import CalibrationError
from vision_submaps.core.geometry import is_rotation, se3, se3_inverse

Array = NDArray[np.float64]

#: Names other formats give the lens models of :data:`~vision_submaps.camera.rig.DISTORTION_MODELS`
#: (EuRoC/Kalibr ``distortion_model``, ROS ``plumb_bob``, ...).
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


# ---------------------------------------------------------------------- YAML fields (EuRoC, Kalibr)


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
        (model, coefficients): the model as :data:`~vision_submaps.camera.rig.DISTORTION_MODELS` names it.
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


# ---------------------------------------------------------------------- EuRoC sensor.yaml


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


# ---------------------------------------------------------------------- KITTI calib.txt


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


# ---------------------------------------------------------------------- Kalibr camchain.yaml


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
