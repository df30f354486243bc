"""EuRoC, KITTI and Kalibr rig importers (and the EuRoC writer): round trips and errors naming file and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.camera.rigs import euroc_files, fisheye_rig, raw_rig
from vision_submaps.camera.dataset_rigs import (
    read_euroc_rig,
    read_kalibr_rig,
    read_kitti_rig,
    write_euroc_rig,
)
from vision_submaps.camera.opencv_yaml import read_rig, write_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import CalibrationError


def test_euroc_rig_round_trip(tmp_path: Path) -> None:
    rig = raw_rig()
    cam0, cam1 = write_euroc_rig(
        tmp_path / "cam0" / "sensor.yaml", tmp_path / "cam1" / "sensor.yaml", rig, 20.0
    )
    again = read_euroc_rig(cam0, cam1)
    assert again.allclose(rig, atol=1e-12) and not again.is_rectified
    assert np.allclose(again.R1, rig.R1, atol=1e-12) and again.baseline_m == pytest.approx(
        rig.baseline_m, rel=1e-12
    )
    assert "rate_hz: 20.0" in cam0.read_text()
    # A rate measured from timestamps (1 / median step) is written as the rate, not its rounding error.
    cam0, _ = write_euroc_rig(tmp_path / "r0.yaml", tmp_path / "r1.yaml", rig, 1.0 / (0.15 - 0.1))
    assert "rate_hz: 20.0\n" in cam0.read_text()
    ideal = StereoRig.rectified(320, 240, 200.0, 0.12)
    cam0, cam1 = write_euroc_rig(tmp_path / "i0.yaml", tmp_path / "i1.yaml", ideal)
    again = read_euroc_rig(cam0, cam1)
    assert again.is_rectified and again.allclose(ideal, atol=1e-12)
    assert not np.any(again.dist_left) and "rate_hz" not in cam0.read_text()
    eight = StereoRig(
        rig.K_left,
        np.full(8, 0.01),
        rig.K_right,
        rig.dist_right,
        rig.R_right_left,
        rig.t_right_left_m,
        rig.image_size,
    )
    with pytest.raises(
        CalibrationError, match=r"b0.yaml: radial-tangential distortion needs 4 or 5 coefficients, got 8"
    ):
        write_euroc_rig(tmp_path / "b0.yaml", tmp_path / "b1.yaml", eight)
    K_skew = rig.K_right.copy()
    K_skew[0, 1] = 0.5
    skewed = StereoRig(
        rig.K_left,
        rig.dist_left,
        K_skew,
        rig.dist_right,
        rig.R_right_left,
        rig.t_right_left_m,
        rig.image_size,
    )
    with pytest.raises(CalibrationError, match=r"b1.yaml: skew 0.5"):
        write_euroc_rig(tmp_path / "b0.yaml", tmp_path / "b1.yaml", skewed)
    assert not (tmp_path / "b0.yaml").exists()  # nothing written when the rig cannot be expressed


def test_kitti_and_kalibr_importers(tmp_path: Path) -> None:
    calib = tmp_path / "calib.txt"
    f, cx, cy, b = 718.856, 607.1928, 185.2157, 0.537
    P0 = [f, 0, cx, 0, 0, f, cy, 0, 0, 0, 1, 0]
    P1 = [f, 0, cx, -f * b, 0, f, cy, 0, 0, 0, 1, 0]
    calib.write_text(
        "P0: "
        + " ".join(map(str, P0))
        + "\nP1: "
        + " ".join(map(str, P1))
        + "\nP2: "
        + " ".join(map(str, P0))
        + "\n"
    )
    rig = read_kitti_rig(calib, (1241, 376))
    assert rig.is_rectified and rig.baseline_m == pytest.approx(b) and rig.focal_px == pytest.approx(f)
    calib.write_text("P0: 1 2 3\n")
    with pytest.raises(CalibrationError, match="12"):
        read_kitti_rig(calib, (1241, 376))

    chain = tmp_path / "camchain.yaml"
    chain.write_text(
        """cam0:
  camera_model: pinhole
  intrinsics: [458.6, 457.3, 367.2, 248.4]
  distortion_model: radtan
  distortion_coeffs: [-0.28, 0.07, 0.0002, 0.00002]
  resolution: [752, 480]
cam1:
  T_cn_cnm1:
  - [0.99999, -0.0023, -0.0003, -0.1101]
  - [0.0023, 0.99992, 0.0140, 0.0004]
  - [0.0003, -0.0140, 0.99990, -0.0009]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  intrinsics: [457.6, 456.1, 380.0, 255.2]
  distortion_model: radtan
  distortion_coeffs: [-0.28, 0.07, -0.0001, -0.00004]
  resolution: [752, 480]
"""
    )
    rig = read_kalibr_rig(chain)
    assert rig.baseline_m == pytest.approx(0.1101, abs=2e-3)
    assert rig.K_right[0, 2] == pytest.approx(380.0)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("intrinsics: [", "intrinsics: [abc, ", r"cam1/sensor.yaml: 'intrinsics' is not a list of numbers"),
        ("intrinsics: [455.0", "intrinsics: [-1.0", r"cam1/sensor.yaml: 'intrinsics' has focal lengths -1, 454;"),
        ("intrinsics: [455.0", "intrinsics: [.nan", r"cam1/sensor.yaml: 'intrinsics' has non-finite values"),
        ("distortion_coefficients: [", "distortion_coefficients: [x, ", r"'distortion_coefficients' is not a list of numbers"),
        ("distortion_coefficients: [-0.27", "distortion_coefficients: [.inf", r"'distortion_coefficients' has non-finite"),
        ("resolution: [640, 480]", "resolution: [640.5, 480]", r"'resolution' is \[640.5, 480.0\], not two positive whole"),
        ("resolution: [640, 480]", "resolution: [752, 480]", r"cam1/sensor.yaml: resolution 752x480 differs from cam0's 640x480"),
        ("resolution: [640, 480]", "size: [640, 480]", r"cam1/sensor.yaml: missing 'resolution'"),
        ("  rows: 4\n", "  rows: 3\n", None),  # rows/cols are informative only: the 16 values decide
        ("  data: [", "  data: [7.0, 1.0, 2.0, 0.0, ", r"'T_BS' has 20 values, expected 4x4"),
        ("intrinsics: [455.0", "intrinsics: {455.0", r"cam1/sensor.yaml: not valid YAML at line 18 "),
    ],
)  # fmt: skip
def test_euroc_rig_errors_name_the_file_and_the_field(
    tmp_path: Path, old: str, new: str, message: str | None
) -> None:
    cam0, cam1 = euroc_files(tmp_path)
    text = cam1.read_text()
    assert old in text, old
    cam1.write_text(text.replace(old, new, 1))
    if message is None:
        assert read_euroc_rig(cam0, cam1).allclose(raw_rig(), atol=1e-12)
        return
    with pytest.raises(CalibrationError, match=message) as info:
        read_euroc_rig(cam0, cam1)
    assert "\n" not in str(info.value)


def test_euroc_rig_rejects_a_non_rigid_body_transform(tmp_path: Path) -> None:
    cam0, cam1 = euroc_files(tmp_path)
    text = cam0.read_text()
    cam0.write_text(text.replace("  data: [1.0, 0.0, 0.0, 0.0,", "  data: [2.0, 0.0, 0.0, 0.0,", 1))
    with pytest.raises(CalibrationError, match=r"cam0/sensor.yaml: 'T_BS' is not a rigid transform"):
        read_euroc_rig(cam0, cam1)


def test_kitti_and_kalibr_errors_name_the_file_and_the_field(tmp_path: Path) -> None:
    calib = tmp_path / "calib.txt"
    row = "718.9 0 607.2 {} 0 718.9 185.2 0 0 0 1 0"
    calib.write_text(f"P0: {row.format(0)}\nP1: {row.format(-386.1)}\nTr: not numbers here\n")
    rig = read_kitti_rig(calib, (1241, 376))  # rows other than P0 and P1 are not read
    assert rig.baseline_m == pytest.approx(386.1 / 718.9, rel=1e-12)
    calib.write_text(f"P0: {row.format(0)}\nP1: {row.format('x')}\n")
    with pytest.raises(CalibrationError, match=r"calib.txt: row 'P1' \(line 2\) is not a list of numbers"):
        read_kitti_rig(calib, (1241, 376))
    calib.write_text(f"P0: {row.format('nan')}\nP1: {row.format(-386.1)}\n")
    with pytest.raises(CalibrationError, match=r"calib.txt: P0 has non-finite values"):
        read_kitti_rig(calib, (1241, 376))

    chain = tmp_path / "camchain.yaml"
    cam = "  camera_model: pinhole\n  intrinsics: [458.6, 457.3, 367.2, 248.4]\n  distortion_model: radtan\n"
    cam += "  distortion_coeffs: {}\n  resolution: {}\n"
    T = "  T_cn_cnm1: [[1, 0, 0, -0.11], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n"
    good = "[-0.28, 0.07, 0.0002, 0.00002]"
    chain.write_text(
        "cam0:\n" + cam.format(good, "[752, 480]") + "cam1:\n" + T + cam.format(good, "[752, 480]")
    )
    assert read_kalibr_rig(chain).baseline_m == pytest.approx(0.11, rel=1e-9)
    chain.write_text(
        "cam0:\n" + cam.format(good, "[752, 480]") + "cam1:\n" + T + cam.format("[a, b, c, d]", "[752, 480]")
    )
    with pytest.raises(
        CalibrationError, match=r"camchain.yaml: 'cam1.distortion_coeffs' is not a list of numbers"
    ):
        read_kalibr_rig(chain)
    chain.write_text(
        "cam0:\n" + cam.format(good, "[752, 480]") + "cam1:\n" + T + cam.format(good, "[640, 480]")
    )
    with pytest.raises(
        CalibrationError, match=r"camchain.yaml: cam1.resolution 640x480 differs from cam0's 752x480"
    ):
        read_kalibr_rig(chain)
    chain.write_text(
        "cam0:\n"
        + cam.format(good, "[752, 480]")
        + "cam1:\n"
        + T.replace("[0, 0, 0, 1]", "[0, 0, 1, 1]")
        + cam.format(good, "[752, 480]")
    )
    with pytest.raises(CalibrationError, match=r"camchain.yaml: 'cam1.T_cn_cnm1' is not a rigid transform"):
        read_kalibr_rig(chain)  # fmt: skip


def test_fisheye_rig_formats_round_trip_and_refuse_what_does_not_fit(tmp_path: Path) -> None:
    rig, _, _ = fisheye_rig()
    cam0, cam1 = write_euroc_rig(tmp_path / "cam0" / "sensor.yaml", tmp_path / "cam1" / "sensor.yaml", rig)
    assert "distortion_model: equidistant" in cam0.read_text()
    again = read_euroc_rig(cam0, cam1)
    assert again.distortion_model == "equidistant" and again.allclose(rig, atol=1e-12)
    assert np.allclose(again.P2, rig.P2, atol=1e-9)  # T read as a column of T_BS: rectified all the same
    back = read_rig(write_rig(tmp_path / "rig.yaml", rig))
    assert back.distortion_model == "equidistant" and back.allclose(rig, atol=1e-12)
    assert np.allclose(back.P2, rig.P2, atol=1e-9)
    assert "distortion_model" not in write_rig(tmp_path / "radtan.yaml", raw_rig()).read_text()
    # A fisheye lens without distortion coefficients is still a fisheye: never taken as rectified.
    flat = StereoRig(
        rig.K_left,
        np.zeros(4),
        rig.K_left,
        np.zeros(4),
        np.eye(3),
        [-0.1, 0, 0],
        (320, 240),
        distortion_model="equidistant",
    )
    assert not flat.is_rectified and not flat.allclose(
        StereoRig(rig.K_left, np.zeros(4), rig.K_left, np.zeros(4), np.eye(3), [-0.1, 0, 0], (320, 240))
    )
    kalibr = tmp_path / "camchain.yaml"
    kalibr.write_text(
        "cam0:\n  camera_model: pinhole\n  intrinsics: [150.0, 149.0, 161.0, 118.0]\n"
        "  distortion_model: equidistant\n  distortion_coeffs: [0.02, -0.01, 0.004, -0.001]\n"
        "  resolution: [320, 240]\ncam1:\n  camera_model: pinhole\n  intrinsics: [150.0, 149.0, 161.0, 118.0]\n"
        "  distortion_model: radtan\n  distortion_coeffs: [0.02, -0.01, 0.004, -0.001]\n"
        "  resolution: [320, 240]\n  T_cn_cnm1:\n  - [1.0, 0.0, 0.0, -0.12]\n  - [0.0, 1.0, 0.0, 0.0]\n"
        "  - [0.0, 0.0, 1.0, 0.0]\n  - [0.0, 0.0, 0.0, 1.0]\n"
    )
    with pytest.raises(CalibrationError, match="camchain.yaml: the cameras have different lens models"):
        read_kalibr_rig(kalibr)
    kalibr.write_text(kalibr.read_text().replace("distortion_model: radtan", "distortion_model: equidistant"))
    assert read_kalibr_rig(kalibr).distortion_model == "equidistant"
    kalibr.write_text(
        kalibr.read_text().replace(
            "[0.02, -0.01, 0.004, -0.001]\n  resolution", "[0.02, -0.01, 0.004, -0.001, 0.0]\n  resolution", 1
        )
    )
    with pytest.raises(CalibrationError, match="equidistant distortion needs 4 coefficients"):
        read_kalibr_rig(kalibr)
    from vision_submaps.calibration.boards import ChessboardSpec
    from vision_submaps.core.errors import ConfigError
    from vision_submaps.synthetic.boards import render_board_set

    with pytest.raises(ConfigError, match="radial-tangential lenses; the rig \\(fisheye\\) has equidistant"):
        render_board_set(ChessboardSpec(9, 6, 0.03), rig)
    bad = cam0.read_text().replace("equidistant", "omni")
    cam0.write_text(bad)
    with pytest.raises(CalibrationError, match="distortion model 'omni' is not supported"):
        read_euroc_rig(cam0, cam1)
