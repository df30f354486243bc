"""The turn between two frames from their thumbnails, and the odometry it guides (fast turns on the spot)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tests.mapping.test_odometry import CAM, SIGMA_PX, _frame, _pose_error
from vision_submaps.core.config import load_config
from vision_submaps.core.errors import ConfigError
from vision_submaps.core.geometry import se3, so3_exp, so3_log
from vision_submaps.core.types import StereoKeypoints, StereoLandmarks
from vision_submaps.frontend.photometric import make_thumbnail
from vision_submaps.mapping.compass import align_rotation
from vision_submaps.mapping.observation import observe
from vision_submaps.mapping.odometry import (
    OdometryConfig,
    estimate_relative_pose,
    estimate_relative_pose_keypoints,
)
from vision_submaps.mapping.prediction import (
    FrameOdometry,
    PreviousFrame,
    estimate_relative_pose_guided,
    frame_odometry,
)
from vision_submaps.run.pipeline import PipelineConfig

K = np.array([[CAM.fx_px, 0, CAM.cx_px], [0, CAM.fy_px, CAM.cy_px], [0, 0, 1.0]])


def _texture(seed: int, sigma: float = 12.0) -> np.ndarray:
    """A seeded random texture with structure at the scale of objects (the scene of a turn)."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random((480, 640)).astype(np.float32), (0, 0), sigma)
    img = (img - img.min()) / (img.max() - img.min())
    return np.clip(255 * img, 0, 255).astype(np.uint8)


def _rotated(img: np.ndarray, R_cur_prev: np.ndarray) -> np.ndarray:
    """The view after a pure rotation (``X_cur = R X_prev``): the homography ``K R K^-1``."""
    return cv2.warpPerspective(img, K @ R_cur_prev @ np.linalg.inv(K), (640, 480), flags=cv2.INTER_LINEAR)


@pytest.mark.parametrize("yaw_deg", [-50.0, 8.0, 36.0, 56.0])
def test_a_fast_turn_is_found_from_the_thumbnails(yaw_deg: float) -> None:
    """Turns of 8-56° between two frames (56° leaves a third of the view shared): within 0.5°."""
    R = so3_exp(np.deg2rad([1.2, yaw_deg, -0.8]))
    prev = _texture(0)
    # The current view of a wider scene: what the previous frame showed, warped, and new texture elsewhere.
    cur = _rotated(prev, R)
    fresh = _texture(1)
    unseen = _rotated(np.full_like(prev, 255), R) == 0
    cur[unseen] = fresh[unseen]
    turn = align_rotation(make_thumbnail(prev), make_thumbnail(cur), CAM)
    assert turn.ok, turn.reason
    err = np.rad2deg(np.linalg.norm(so3_log(turn.R_cur_prev.T @ R)))
    assert err < 0.5, f"turn error {err:.2f}°"
    assert turn.ncc > 0.9


def test_no_turn_from_a_plain_wall_or_a_view_that_any_turn_aligns() -> None:
    rng = np.random.default_rng(2)
    plain = np.clip(128 + rng.normal(0, 1.5, (480, 640)), 0, 255).astype(np.uint8)
    moved = np.clip(128 + rng.normal(0, 1.5, (480, 640)), 0, 255).astype(np.uint8)
    turn = align_rotation(make_thumbnail(plain), make_thumbnail(moved), CAM)
    assert not turn.ok and "no alignment" in turn.reason
    # Plain walls between a darker floor and a lighter ceiling: every yaw aligns the same rows as well.
    rows = np.linspace(60, 200, 480)[:, None]
    banded = np.clip(rows + rng.normal(0, 1.0, (480, 640)), 0, 255).astype(np.uint8)
    turned = np.clip(rows + rng.normal(0, 1.0, (480, 640)), 0, 255).astype(np.uint8)
    turn = align_rotation(make_thumbnail(banded), make_thumbnail(turned), CAM)
    assert not turn.ok and "ambiguous" in turn.reason, turn.reason
    np.testing.assert_array_equal(turn.R_cur_prev, np.eye(3))


def _turn_frames(
    rng: np.random.Generator, T_prev_cur: np.ndarray, n: int = 400, copies: int = 4
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stereo pixels of points seen in two frames, each descriptor shared by ``copies`` points (look-alikes).

    Returns the previous frame's pixels, descriptors and point indices, then the current frame's."""
    X = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(-1.5, 1.5, n), rng.uniform(1.5, 5, n)])
    z0, _, _, c0 = observe(CAM, np.eye(3), np.zeros(3), X)
    z1, _, _, c1 = observe(CAM, T_prev_cur[:3, :3], T_prev_cur[:3, 3], X)

    def inside(z: np.ndarray, c: np.ndarray) -> np.ndarray:
        return (c[:, 2] > 0.3) & (np.abs(z[:, 0] - 320) < 315) & (np.abs(z[:, 1] - 240) < 235) & (z[:, 2] > 2)

    ok0, ok1 = inside(z0, c0), inside(z1, c1)
    assert 25 <= (ok0 & ok1).sum() <= 90, (ok0 & ok1).sum()  # a third of the view shared
    base = rng.normal(size=(n // copies + 1, 128))
    desc = np.repeat(base, copies, axis=0)[:n][rng.permutation(n)]
    d0 = desc + rng.normal(0, 0.02, desc.shape)
    d1 = desc + rng.normal(0, 0.02, desc.shape)
    d0 /= np.linalg.norm(d0, axis=1, keepdims=True)
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    z0 = z0 + rng.normal(0, SIGMA_PX, z0.shape)
    z1 = z1 + rng.normal(0, SIGMA_PX, z1.shape)
    i0, i1 = np.flatnonzero(ok0), np.flatnonzero(ok1)
    return z0[i0], d0[i0], i0, z1[i1], d1[i1], i1


def _binary(rng: np.random.Generator, n: int, copies: int) -> np.ndarray:
    """ORB-like 256-bit descriptors, each shared by ``copies`` points."""
    base = rng.integers(0, 256, size=(n // copies + 1, 32), dtype=np.uint8)
    return np.repeat(base, copies, axis=0)[:n][rng.permutation(n)]


def test_the_turn_guides_matching_where_the_whole_image_ratio_test_fails() -> None:
    """A 50° turn with look-alikes (each descriptor four times): matching over the whole image fails the
    ratio test; matching near where a 1°-off turn predicts each point finds the pose within 0.3° and 2 cm,
    from region landmarks and from corner keypoints alike."""
    rng = np.random.default_rng(4)
    T = se3(so3_exp(np.deg2rad([0.5, -50.0, 0.3])), [0.01, 0.0, 0.02])
    z0, d0, i0, z1, d1, i1 = _turn_frames(rng, T)
    prev, cur = _frame(z0, d0), _frame(z1, d1)
    cfg = OdometryConfig(pixel_sigma_px=SIGMA_PX, keypoint_pixel_sigma_px=SIGMA_PX)
    assert not estimate_relative_pose(prev, cur, CAM, 0.05, cfg).ok
    rough = so3_exp(np.deg2rad([0.0, -51.0, 0.0])).T  # the thumbnails' turn, X_cur = R X_prev, 1° off
    res, from_kp = estimate_relative_pose_guided(prev, cur, None, None, rough, CAM, 0.05, cfg)
    assert res.ok and not from_kp, res.reason
    err = _pose_error(res.T_prev_cur, T)
    assert np.rad2deg(np.linalg.norm(err[:3])) < 0.3 and np.linalg.norm(err[3:]) < 0.02
    assert res.n_inliers >= 0.8 * len(np.intersect1d(i0, i1))

    bits = _binary(rng, 400, copies=4)
    kp_prev, kp_cur = StereoKeypoints(z0, bits[i0]), StereoKeypoints(z1, bits[i1])
    assert not estimate_relative_pose_keypoints(kp_prev, kp_cur, CAM, 0.05, cfg).ok
    empty = StereoLandmarks.empty()
    res_kp, from_kp = estimate_relative_pose_guided(empty, empty, kp_prev, kp_cur, rough, CAM, 0.05, cfg)
    assert res_kp.ok and from_kp, res_kp.reason
    err = _pose_error(res_kp.T_prev_cur, T)
    assert np.rad2deg(np.linalg.norm(err[:3])) < 0.3 and np.linalg.norm(err[3:]) < 0.02
    # A turn prior 10° off predicts every point 70 px from where it is: no match, no pose.
    wrong = so3_exp(np.deg2rad([0.0, -60.0, 0.0])).T
    res_wrong, _ = estimate_relative_pose_guided(prev, cur, kp_prev, kp_cur, wrong, CAM, 0.05, cfg)
    assert not res_wrong.ok


def test_a_turn_beyond_the_field_of_view_is_an_implausible_jump() -> None:
    """The jump check is geometric: a turn up to the field of view passes (56° at 20 Hz is 19.5 rad/s), one
    beyond it cannot have been seen in both frames; the removed rate setting names the reason."""
    rng = np.random.default_rng(5)
    T = se3(so3_exp(np.deg2rad([0.0, -30.0, 0.0])), [0.0, 0.0, 0.02])
    z0, d0, _, z1, d1, _ = _turn_frames(rng, T, copies=1)
    res = estimate_relative_pose(
        _frame(z0, d0), _frame(z1, d1), CAM, 0.02, OdometryConfig(pixel_sigma_px=SIGMA_PX)
    )
    assert res.ok, res.reason  # 30° in 20 ms: 26 rad/s
    assert np.rad2deg(CAM.horizontal_fov_rad) == pytest.approx(74.6, abs=0.1)
    with pytest.raises(ConfigError, match="field of view"):
        load_config(PipelineConfig, None, ["mapping.odometry.experimental.max_angular_speed_rad_s=4"])


def test_keypoint_odometry_still_needs_matches() -> None:
    """Frames without corners: the keypoint odometry fails as before, and so does the guided matching."""
    empty = StereoKeypoints.empty()
    res = estimate_relative_pose_keypoints(empty, empty, CAM, 0.05, OdometryConfig())
    assert not res.ok and "few" in res.reason
    none = StereoLandmarks.empty()
    guided, from_kp = estimate_relative_pose_guided(
        none, none, empty, empty, np.eye(3), CAM, 0.05, OdometryConfig()
    )
    assert not guided.ok and not from_kp and "few guided matches" in guided.reason


def test_the_turn_alone_predicts_only_where_it_refutes_constant_velocity() -> None:
    """Frames with no landmark to register: a 40° turn after a 5° one replaces constant velocity (the turn
    alone, within 0.5°); after a 39° one constant velocity stands (1° apart, inside its 4.8° bound at 20 Hz)."""
    R = so3_exp(np.deg2rad([0.0, 40.0, 0.0]))  # X_cur = R X_prev
    prev_img = _texture(7)
    cur_img = _rotated(prev_img, R)
    unseen = _rotated(np.full_like(prev_img, 255), R) == 0
    cur_img[unseen] = _texture(8)[unseen]
    empty = StereoLandmarks.empty()
    cfg = OdometryConfig()

    def odometry(last_turn_deg: float) -> FrameOdometry:
        last = se3(so3_exp(np.deg2rad([0.0, last_turn_deg, 0.0])).T, [0.0, 0.0, 0.02])
        prev = PreviousFrame(empty, None, make_thumbnail(prev_img), last, 0.05)
        return frame_odometry(prev, empty, None, make_thumbnail(cur_img), CAM, 0.05, cfg, (0.5, 0.5))

    fast = odometry(5.0)
    assert fast.turn_only and fast.independent and fast.vo is not None and fast.vo.ok
    err = np.rad2deg(np.linalg.norm(so3_log(fast.vo.T_prev_cur[:3, :3] @ R)))
    assert err < 0.5, err
    np.testing.assert_allclose(fast.vo.T_prev_cur[:3, 3], [0.0, 0.0, 0.02], atol=1e-9)  # constant velocity's
    steady = odometry(39.0)
    assert not steady.turn and (steady.vo is None or not steady.vo.ok)
    off = frame_odometry(
        PreviousFrame(empty, None, make_thumbnail(prev_img), np.eye(4), 0.05),
        empty, None, make_thumbnail(cur_img), CAM, 0.05, OdometryConfig(compass=False), (0.5, 0.5),
    )  # fmt: skip
    assert not off.turn
