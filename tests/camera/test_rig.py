"""Stereo rig model: validation, rectification of radial-tangential and fisheye rigs, row alignment."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.camera.rigs import fisheye_rig, raw_rig
from tests.conftest import shared_data
from vision_submaps.camera.dataset_rigs import read_euroc_rig
from vision_submaps.camera.rig import StereoRig, row_misalignment_px
from vision_submaps.core.errors import CalibrationError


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


def test_image_size_problem() -> None:
    rig = raw_rig()
    assert rig.image_size_problem(640, 480) is None
    assert (
        rig.image_size_problem(752, 480)
        == "the images are 752x480 but the rig (test) is calibrated for 640x480"
    )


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


# ------------------------------------------------------------------ fisheye (equidistant) rigs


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
    from vision_submaps.calibration.quality import rectified_epipolar_errors

    assert np.max(rectified_epipolar_errors(rig, pl.reshape(-1, 2), pr.reshape(-1, 2))) < 1e-4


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
