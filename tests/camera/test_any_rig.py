"""read_any_rig: every rig format detected from the path, and errors that list the accepted formats."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.camera.rigs import edited_rig_file, euroc_files, raw_rig
from tests.conftest import shared_data
from vision_submaps.camera.any_rig import RIG_FORMATS, read_any_rig
from vision_submaps.camera.dataset_rigs import read_euroc_rig, write_euroc_rig
from vision_submaps.camera.opencv_yaml import write_rig
from vision_submaps.core.errors import CalibrationError


def test_read_any_rig_detects_every_format(tmp_path: Path) -> None:
    """Rig YAML, EuRoC (mav0, its parent, a camera folder or file), Kalibr, KITTI (file or folder): same rig."""
    truth = raw_rig()
    rig_file = write_rig(tmp_path / "project" / "rig.yaml", truth)
    (tmp_path / "project" / "sequence.yaml").write_text("name: x\nrig: rig.yaml\n")
    for path in (rig_file, tmp_path / "project"):
        assert read_any_rig(path).allclose(truth, atol=1e-12), path
    cam0, cam1 = euroc_files(tmp_path / "euroc")
    for path in (tmp_path / "euroc", tmp_path / "euroc" / "mav0", cam0, cam1, cam1.parent):
        rig = read_any_rig(path)
        assert rig.allclose(truth, atol=1e-12) and rig.source == str(tmp_path / "euroc" / "mav0"), path

    chain = tmp_path / "camchain.yaml"
    chain.write_text(
        "cam0:\n  intrinsics: [450, 452, 330, 245]\n  resolution: [640, 480]\n"
        "cam1:\n  T_cn_cnm1: [[1, 0, 0, -0.11], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n"
        "  intrinsics: [450, 452, 330, 245]\n  resolution: [640, 480]\n"
    )
    rig = read_any_rig(chain)
    assert rig.K_left[1, 1] == 452.0 and rig.baseline_m == pytest.approx(0.11, rel=1e-9)

    kitti = tmp_path / "kitti" / "00"
    (kitti / "image_0").mkdir(parents=True)
    row = "718.9 0 607.2 {} 0 718.9 185.2 0 0 0 1 0"
    (kitti / "calib.txt").write_text(f"P0: {row.format(0)}\nP1: {row.format(-386.1)}\n")
    with pytest.raises(CalibrationError, match=r"calib.txt: a KITTI calib.txt has no image size"):
        read_any_rig(kitti / "calib.txt")
    rig = read_any_rig(kitti / "calib.txt", image_size=(1241, 376))
    assert rig.is_rectified and rig.image_size == (1241, 376)
    assert rig.baseline_m == pytest.approx(386.1 / 718.9, rel=1e-12)
    cv2.imwrite(str(kitti / "image_0" / "000000.png"), np.zeros((370, 1226), np.uint8))
    for path in (kitti, kitti / "calib.txt"):
        assert read_any_rig(path).image_size == (1226, 370), path


def test_read_any_rig_errors_list_the_formats(tmp_path: Path) -> None:
    other = tmp_path / "notes.yaml"
    other.write_text("name: something\nvalue: 3\n")
    for path, problem in (
        (other, "not a rig file of a known format"),
        (tmp_path, "folder holds no rig"),
        (tmp_path / "missing", "not found"),
    ):
        with pytest.raises(CalibrationError) as info:
            read_any_rig(path)
        assert str(info.value) == f"{path}: {problem}; a rig is {RIG_FORMATS}"
    for needle in ("rig YAML", "EuRoC mav0 folder", "Kalibr camchain.yaml", "KITTI odometry calib.txt"):
        assert needle in RIG_FORMATS
    lonely = write_euroc_rig(tmp_path / "a.yaml", tmp_path / "b.yaml", raw_rig())[0]
    with pytest.raises(
        CalibrationError, match=r"a.yaml: is one EuRoC camera's sensor.yaml; give the mav0 folder"
    ):
        read_any_rig(lonely)
    broken = edited_rig_file(tmp_path, "image_width: 640", "image_width: 64O")
    with pytest.raises(CalibrationError, match=r"rig.yaml: 'image_width' is '64O'"):
        read_any_rig(broken)  # a broken rig file is still recognised, and its own problem reported


def test_read_any_rig_on_real_euroc() -> None:
    """The EuRoC micro sequence: its folder, mav0 and cam0/sensor.yaml all give the rig of read_euroc_rig."""
    seq = shared_data("sequences", "euroc_v101_micro")
    truth = read_euroc_rig(seq / "mav0" / "cam0" / "sensor.yaml", seq / "mav0" / "cam1" / "sensor.yaml")
    assert truth.baseline_m == pytest.approx(0.110, abs=1e-3) and truth.image_size == (752, 480)
    for path in (seq, seq / "mav0", seq / "mav0" / "cam0" / "sensor.yaml"):
        assert read_any_rig(path).allclose(truth, atol=0.0), path
