"""Stereo rig model: validation, rectification, rig YAML round trip and importers."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.conftest import shared_data
from vision_submaps.camera.rig import (
    RIG_FORMATS,
    StereoRig,
    read_any_rig,
    read_euroc_rig,
    read_kalibr_rig,
    read_kitti_rig,
    read_rig,
    row_misalignment_px,
    write_euroc_rig,
    write_rig,
)
from vision_submaps.core.errors import CalibrationError
from vision_submaps.core.geometry import so3_exp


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


def _edited_rig_file(tmp_path: Path, old: str, new: str) -> Path:
    """A rig file of :func:`raw_rig` with the first ``old`` replaced by ``new`` (or cut there, for ``new=None``)."""
    text = write_rig(tmp_path / "good.yaml", raw_rig()).read_text()
    assert old in text, old
    path = tmp_path / "rig.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


_M1_HEAD = "M1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("image_width: 640", "image_width: 64O", r"'image_width' is '64O', not a whole number of pixels \(line 3\)"),
        ("image_width: 640", "image_width: abc", r"'image_width' is 'abc', not a whole number"),
        ("image_height: 480", "image_height: 0", r"'image_height' is 0, not a positive whole number"),
        ("image_height: 480", "image_height: 480.5", r"'image_height' is 480.5, not a positive whole number"),
        ("image_height: 480", "image_hieght: 480", r"missing number 'image_height'"),
        ("D1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d", "D1: !!opencv-matrix\n   rows: 1\n   cols: 5",
         r"'D1' has no 'dt' entry \(is the file truncated\?\)"),
        (_M1_HEAD, "M1: !!opencv-matrix\n   rows: 2\n   cols: 3\n   dt: d\n", r"'M1' has a different number of 'data' values"),
        (_M1_HEAD + "   data: [ 450.,", _M1_HEAD + "   data: [ abc,", r"'M1' has non-numeric 'data' values"),
        (_M1_HEAD + "   data: [", "M1: [", r"'M1' is not an OpenCV matrix"),
        ("R: !!opencv-matrix\n   rows: 3\n   cols: 3", "R: !!opencv-matrix\n   rows: 1\n   cols: 9", r"'R' is 1x9, expected 3x3"),
        ("T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [",
         "T: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n   data: [ 0.,", r"'T' is 4x1, expected 3x1"),
        ("D2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [",
         "D2: !!opencv-matrix\n   rows: 1\n   cols: 6\n   dt: d\n   data: [ 0.,", r"'D2' is 1x6; distortion is a 1xk vector"),
        ("   data: [ 455.,", "   data: [ .nan,", r"'M2' has non-finite values"),
        (_M1_HEAD + "   data: [ 450.,", _M1_HEAD + "   data: [ -450.,", r"'M1' is not a camera matrix"),
        ("image_width: 640", "image_width: [", r"not valid OpenCV FileStorage YAML: the parser stopped at line 4 \('image_height: 480'\)"),
    ],
)  # fmt: skip
def test_rig_file_errors_name_the_file_and_the_field(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    """Each broken rig file gives one line naming the file and the field, never OpenCV's own error text."""
    path = _edited_rig_file(tmp_path, old, new)
    with pytest.raises(CalibrationError, match=message) as info:
        read_rig(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and "\n" not in text and "OpenCV(" not in text
    assert info.value.path == path


def test_truncated_and_empty_rig_files(tmp_path: Path) -> None:
    text = write_rig(tmp_path / "good.yaml", raw_rig()).read_text()
    cut = tmp_path / "cut.yaml"
    cut.write_text(text[: text.index("   dt: d", text.index("D1:"))])  # the file stops inside D1
    with pytest.raises(CalibrationError, match=r"cut.yaml: 'D1' has no 'dt' entry"):
        read_rig(cut)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(CalibrationError, match=r"empty.yaml: empty or not a text file"):
        read_rig(empty)
    with pytest.raises(CalibrationError, match=r"is a folder, not a rig file"):
        read_rig(tmp_path)


def _euroc_files(root: Path) -> tuple[Path, Path]:
    return write_euroc_rig(
        root / "mav0" / "cam0" / "sensor.yaml", root / "mav0" / "cam1" / "sensor.yaml", raw_rig()
    )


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
    cam0, cam1 = _euroc_files(tmp_path)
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
    cam0, cam1 = _euroc_files(tmp_path)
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


def test_image_size_problem() -> None:
    rig = raw_rig()
    assert rig.image_size_problem(640, 480) is None
    assert (
        rig.image_size_problem(752, 480)
        == "the images are 752x480 but the rig (test) is calibrated for 640x480"
    )


def test_read_any_rig_detects_every_format(tmp_path: Path) -> None:
    """Rig YAML, EuRoC (mav0, its parent, a camera folder or file), Kalibr, KITTI (file or folder): same rig."""
    truth = raw_rig()
    rig_file = write_rig(tmp_path / "project" / "rig.yaml", truth)
    (tmp_path / "project" / "sequence.yaml").write_text("name: x\nrig: rig.yaml\n")
    for path in (rig_file, tmp_path / "project"):
        assert read_any_rig(path).allclose(truth, atol=1e-12), path
    cam0, cam1 = _euroc_files(tmp_path / "euroc")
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
    broken = _edited_rig_file(tmp_path, "image_width: 640", "image_width: 64O")
    with pytest.raises(CalibrationError, match=r"rig.yaml: 'image_width' is '64O'"):
        read_any_rig(broken)  # a broken rig file is still recognised, and its own problem reported


def test_read_any_rig_on_real_euroc() -> None:
    """The EuRoC micro sequence: its folder, mav0 and cam0/sensor.yaml all give the rig of read_euroc_rig."""
    seq = shared_data("sequences", "euroc_v101_micro")
    truth = read_euroc_rig(seq / "mav0" / "cam0" / "sensor.yaml", seq / "mav0" / "cam1" / "sensor.yaml")
    assert truth.baseline_m == pytest.approx(0.110, abs=1e-3) and truth.image_size == (752, 480)
    for path in (seq, seq / "mav0", seq / "mav0" / "cam0" / "sensor.yaml"):
        assert read_any_rig(path).allclose(truth, atol=0.0), path


# ------------------------------------------------------------------ fisheye (equidistant) rigs


def fisheye_rig() -> tuple[StereoRig, np.ndarray, np.ndarray]:
    """A wide-angle equidistant rig, and the rotations ``Q_left``, ``Q_right`` of its cameras from two parallel
    cameras 0.12 m apart (``p_cam = Q p_parallel``)."""
    K = np.array([[150.0, 0.0, 161.0], [0.0, 149.0, 118.0], [0.0, 0.0, 1.0]])
    D = np.array([0.02, -0.01, 0.004, -0.001])
    Ql, Qr = so3_exp([0.0, 0.05, 0.01]), so3_exp([-0.04, -0.02, 0.0])
    R = Qr @ Ql.T
    t = -0.12 * Qr[:, 0]
    return StereoRig(K, D, K.copy(), D.copy(), R, t, (320, 240), "fisheye", "equidistant"), Ql, Qr


def fisheye_view(image: np.ndarray, K0: np.ndarray, rig: StereoRig, Q: np.ndarray, side: str) -> np.ndarray:
    """What a camera of ``rig`` at the same place sees of a pinhole image ``image`` (camera matrix ``K0``),
    turned by ``Q``: each raw pixel's ray is followed back into the pinhole image (bilinear)."""
    w, h = rig.image_size
    K, D = (rig.K_left, rig.dist_left) if side == "left" else (rig.K_right, rig.dist_right)
    uv = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), -1).reshape(
        -1, 1, 2
    )
    ray = cv2.fisheye.undistortPoints(uv, K, D).reshape(-1, 2)
    ray = np.c_[ray, np.ones(len(ray))] @ Q  # into the pinhole camera: Q^T r
    p = ray @ K0.T
    with np.errstate(divide="ignore", invalid="ignore"):
        mx = np.where(p[:, 2] > 0, p[:, 0] / p[:, 2], -1.0).reshape(h, w).astype(np.float32)
        my = np.where(p[:, 2] > 0, p[:, 1] / p[:, 2], -1.0).reshape(h, w).astype(np.float32)
    return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def test_fisheye_rig_rectifies_points_onto_common_rows() -> None:
    rig, Ql, Qr = fisheye_rig()
    assert not rig.is_rectified and rig.summary()["distortion_model"] == "equidistant"
    # The rectified camera keeps the lenses' focal length (balance 0 alone would give less, a wider view).
    assert rig.focal_px == pytest.approx(149.0, rel=1e-6)
    rng = np.random.default_rng(3)
    X = np.c_[rng.uniform(-1.5, 1.5, 200), rng.uniform(-1.0, 1.0, 200), rng.uniform(1.5, 6.0, 200)]
    Xl = X @ Ql.T  # the points in the left fisheye camera
    Xr = Xl @ rig.R_right_left.T + rig.t_right_left_m
    pl = cv2.fisheye.projectPoints(Xl.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), rig.K_left, rig.dist_left)[
        0
    ]
    pr = cv2.fisheye.projectPoints(
        Xr.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), rig.K_right, rig.dist_right
    )[0]
    ql, qr = rig.rectify_points(pl.reshape(-1, 2), "left"), rig.rectify_points(pr.reshape(-1, 2), "right")
    assert np.max(np.abs(ql[:, 1] - qr[:, 1])) < 1e-4
    Z = (Xl @ rig.R1.T)[:, 2]  # depth in the rectified left camera
    assert rig.baseline_m == pytest.approx(0.12, rel=1e-9)
    np.testing.assert_allclose(ql[:, 0] - qr[:, 0], rig.focal_px * 0.12 / Z, rtol=1e-5)
    from vision_submaps.calibration.solve import rectified_epipolar_errors

    assert np.max(rectified_epipolar_errors(rig, pl.reshape(-1, 2), pr.reshape(-1, 2))) < 1e-4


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
    from vision_submaps.calibration.solve import ChessboardSpec
    from vision_submaps.core.errors import ConfigError
    from vision_submaps.synthetic.boards import render_board_set

    with pytest.raises(ConfigError, match="radial-tangential lenses; the rig \\(fisheye\\) has equidistant"):
        render_board_set(ChessboardSpec(9, 6, 0.03), rig)
    bad = cam0.read_text().replace("equidistant", "omni")
    cam0.write_text(bad)
    with pytest.raises(CalibrationError, match="distortion model 'omni' is not supported"):
        read_euroc_rig(cam0, cam1)


def test_fisheye_pairs_are_rectified_onto_common_rows(small_ring_loop: Path) -> None:
    """Rendered pairs seen through a rotated fisheye rig: the rig's rectification puts matches on one row."""
    from vision_submaps.datasets.sequence import open_sequence

    rendered = open_sequence(small_ring_loop)
    K0 = rendered.rectified_rig.K_rect
    rig, Ql, Qr = fisheye_rig()
    raw_dy, rect_dy = [], []
    for frame in list(rendered)[:3]:
        raw_l = fisheye_view(frame.left, K0, rig, Ql, "left")
        raw_r = fisheye_view(frame.right, K0, rig, Qr, "right")
        raw_dy.append(row_misalignment_px(raw_l, raw_r)[0])
        dy, n = row_misalignment_px(*rig.rectify_pair(raw_l, raw_r))
        assert n >= 30
        rect_dy.append(dy)
    assert min(raw_dy) > 3.0 and max(rect_dy) < 0.5, (raw_dy, rect_dy)
