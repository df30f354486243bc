"""Rigs and rig files the camera tests share: a raw radial-tangential rig, a fisheye rig, edited files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vision_submaps.camera.dataset_rigs import write_euroc_rig
from vision_submaps.camera.opencv_yaml import write_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.geometry import so3_exp


def raw_rig() -> StereoRig:
    K1 = np.array([[450.0, 0, 330], [0, 452.0, 245], [0, 0, 1]])
    K2 = np.array([[455.0, 0, 322], [0, 454.0, 238], [0, 0, 1]])
    d1 = np.array([-0.28, 0.07, 2e-4, 1e-5, 0.0])
    d2 = np.array([-0.27, 0.06, -1e-4, 3e-5, 0.0])
    R = so3_exp([0.01, -0.02, 0.005])
    return StereoRig(K1, d1, K2, d2, R, np.array([-0.11, 0.001, 0.0005]), (640, 480), source="test")


def fisheye_rig() -> tuple[StereoRig, np.ndarray, np.ndarray]:
    """A wide-angle equidistant rig, and the rotations ``Q_left``, ``Q_right`` of its cameras from two parallel
    cameras 0.12 m apart (``p_cam = Q p_parallel``)."""
    K = np.array([[150.0, 0.0, 161.0], [0.0, 149.0, 118.0], [0.0, 0.0, 1.0]])
    D = np.array([0.02, -0.01, 0.004, -0.001])
    Ql, Qr = so3_exp([0.0, 0.05, 0.01]), so3_exp([-0.04, -0.02, 0.0])
    R = Qr @ Ql.T
    t = -0.12 * Qr[:, 0]
    return StereoRig(K, D, K.copy(), D.copy(), R, t, (320, 240), "fisheye", "equidistant"), Ql, Qr


def edited_rig_file(tmp_path: Path, old: str, new: str) -> Path:
    """A rig file of :func:`raw_rig` with the first ``old`` replaced by ``new`` (or cut there, for ``new=None``)."""
    text = write_rig(tmp_path / "good.yaml", raw_rig()).read_text()
    assert old in text, old
    path = tmp_path / "rig.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


def euroc_files(root: Path) -> tuple[Path, Path]:
    return write_euroc_rig(
        root / "mav0" / "cam0" / "sensor.yaml", root / "mav0" / "cam1" / "sensor.yaml", raw_rig()
    )
