"""Stereo rig model: validation, rectification, rig YAML round trip and importers."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from vision_submaps.errors import CalibrationError
from vision_submaps.geometry import so3_exp
from vision_submaps.rig import (
    StereoRig,
    read_euroc_rig,
    read_kalibr_rig,
    read_kitti_rig,
    read_rig,
    row_misalignment_px,
    write_euroc_rig,
    write_rig,
)

from .conftest import shared_data


def raw_rig() -> StereoRig:
    K1 = np.array([[450.0, 0, 330], [0, 452.0, 245], [0, 0, 1]])
    K2 = np.array([[455.0, 0, 322], [0, 454.0, 238], [0, 0, 1]])
    d1 = np.array([-0.28, 0.07, 2e-4, 1e-5, 0.0])
    d2 = np.array([-0.27, 0.06, -1e-4, 3e-5, 0.0])
    R = so3_exp([0.01, -0.02, 0.005])
    return StereoRig(K1, d1, K2, d2, R, np.array([-0.11, 0.001, 0.0005]), (640, 480), source="test")


def test_rectified_rig_is_pass_through() -> None:
    rig = StereoRig.rectified(640, 480, 400.0, 0.12)
    assert rig.is_rectified
    assert rig.focal_px == 400.0 and rig.baseline_m == pytest.approx(0.12, abs=1e-12)
    left = np.random.default_rng(0).integers(0, 255, (480, 640), dtype=np.uint8)
    right = left.copy()
    l2, r2 = rig.rectify_pair(left, right)
    assert l2 is left and r2 is right
    # Q maps (x, y, d) to the point with Z = f b / d.
    X = rig.Q @ np.array([100.0, 50.0, 8.0, 1.0])
    assert X[2] / X[3] == pytest.approx(400.0 * 0.12 / 8.0)


def test_raw_rig_rectification_aligns_rows() -> None:
    """A 3D point projected by the raw model lands on the same row in both rectified images."""
    rig = raw_rig()
    assert not rig.is_rectified
    rng = np.random.default_rng(1)
    P_left = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-0.8, 0.8, 50), rng.uniform(2, 6, 50)])
    uv1, _ = cv2.projectPoints(P_left, np.zeros(3), np.zeros(3), rig.K_left, rig.dist_left)
    rvec, _ = cv2.Rodrigues(rig.R_right_left)
    uv2, _ = cv2.projectPoints(P_left, rvec, rig.t_right_left_m, rig.K_right, rig.dist_right)
    r1 = cv2.undistortPoints(uv1, rig.K_left, rig.dist_left, R=rig.R1, P=rig.P1).reshape(-1, 2)
    r2 = cv2.undistortPoints(uv2, rig.K_right, rig.dist_right, R=rig.R2, P=rig.P2).reshape(-1, 2)
    assert np.max(np.abs(r1[:, 1] - r2[:, 1])) < 1e-3
    # Disparity gives the depth in the rectified left frame: Z = f b / d.
    Z_rect = (P_left @ rig.R1.T)[:, 2]
    assert np.allclose(rig.focal_px * rig.baseline_m / (r1[:, 0] - r2[:, 0]), Z_rect, rtol=1e-4)
    assert rig.baseline_m == pytest.approx(np.linalg.norm(rig.t_right_left_m), rel=1e-9)


def test_rig_yaml_round_trip(tmp_path: Path) -> None:
    rig = raw_rig()
    path = write_rig(tmp_path / "rig.yaml", rig)
    again = read_rig(path)
    assert again.allclose(rig, atol=1e-12)
    assert np.allclose(again.P2, rig.P2) and np.allclose(again.Q, rig.Q)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)  # readable by OpenCV itself
    assert np.allclose(fs.getNode("M1").mat(), rig.K_left)
    assert int(fs.getNode("image_width").real()) == 640
    fs.release()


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


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"t_right_left_m": np.zeros(3)}, "baseline"),
        ({"K_left": np.full((3, 3), np.nan)}, "non-finite"),
        ({"K_right": np.eye(2)}, "shape"),
        ({"R_right_left": np.ones((3, 3))}, "rotation"),
        ({"dist_left": np.ones(3)}, "coefficients"),
        ({"image_size": (0, 480)}, "image size"),
    ],
)
def test_bad_calibration_is_rejected(change: dict[str, object], message: str) -> None:
    rig = raw_rig()
    fields = {
        k: getattr(rig, k)
        for k in (
            "K_left",
            "dist_left",
            "K_right",
            "dist_right",
            "R_right_left",
            "t_right_left_m",
            "image_size",
        )
    }
    fields.update(change)
    with pytest.raises(CalibrationError, match=message):
        StereoRig(**fields, source="bad.yaml")  # type: ignore[arg-type]


def test_broken_rig_files(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="not found"):
        read_rig(tmp_path / "missing.yaml")
    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("this: [is, not, a rig\n")
    with pytest.raises(CalibrationError, match="garbage.yaml"):
        read_rig(garbage)
    rig_path = write_rig(tmp_path / "rig.yaml", raw_rig())
    text = rig_path.read_text()
    no_t = tmp_path / "no_t.yaml"
    no_t.write_text(text.replace("T: !!opencv-matrix", "T_unused: !!opencv-matrix"))
    with pytest.raises(CalibrationError, match="missing matrix 'T'"):
        read_rig(no_t)
    zero = StereoRig.rectified(640, 480, 400, 0.1)
    path = write_rig(tmp_path / "zero.yaml", zero)
    path.write_text(
        path.read_text().replace("-1.0000000000000001e-01", "0.").replace("-0.10000000000000001", "0.")
    )
    with pytest.raises(CalibrationError, match="baseline"):
        read_rig(path)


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


def test_euroc_rig_and_real_rectification() -> None:
    """EuRoC V1_01: rectified baseline ≈ 0.110 m and rows aligned to well under a pixel after rectification."""
    root = shared_data("sequences", "euroc_v101_micro", "mav0")
    rig = read_euroc_rig(root / "cam0" / "sensor.yaml", root / "cam1" / "sensor.yaml")
    assert rig.baseline_m == pytest.approx(0.110, abs=1e-3)
    name = sorted((root / "cam0" / "data").iterdir())[10].name
    left = cv2.imread(str(root / "cam0" / "data" / name), cv2.IMREAD_GRAYSCALE)
    right = cv2.imread(str(root / "cam1" / "data" / name), cv2.IMREAD_GRAYSCALE)
    before, n_before = row_misalignment_px(left, right)
    after, n_after = row_misalignment_px(*rig.rectify_pair(left, right))
    assert n_before > 100 and n_after > 100
    assert before > 2.0
    assert after < 0.5
