"""Read a stereo rig in any format the package knows, detected from the path (:func:`read_any_rig`).

A folder is recognised by what it holds (a EuRoC ``mav0``, a project sequence's rig file, a KITTI
``calib.txt``), a file by its top-level keys; the format's own reader (:mod:`~vision_submaps.camera.opencv_yaml`,
:mod:`~vision_submaps.camera.dataset_rigs`) then reads it. :data:`RIG_FORMATS` names the accepted formats for
help texts and error messages.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2

from vision_submaps.camera.dataset_rigs import _load_yaml, read_euroc_rig, read_kalibr_rig, read_kitti_rig
from vision_submaps.camera.opencv_yaml import read_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import CalibrationError
from vision_submaps.core.formats import list_images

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
    """Read a stereo rig in any format the package knows, detected from the path (see :data:`RIG_FORMATS`).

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
