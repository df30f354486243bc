"""Stereo front end: disparity and NEES on rendered planes, repeatability over consecutive rendered frames, the
parallel modes and the worker process, bad input and the rectification check."""

from __future__ import annotations

import signal
from dataclasses import replace

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import CalibrationError, ConfigError, InputError, VisionSubmapsError
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.ellipses import ellipse_iou
from vision_submaps.frontend.photometric import ContrastConfig
from vision_submaps.frontend.rectification import check_rectified
from vision_submaps.frontend.regions import detect_regions
from vision_submaps.frontend.stereo import StereoFrontend, match_and_triangulate

W, H = 640, 480
CAM = StereoCamera(
    fx_px=500.0, fy_px=500.0, cx_px=319.5, cy_px=239.5, baseline_m=0.12, width_px=W, height_px=H
)
K = np.array([[CAM.fx_px, 0, CAM.cx_px], [0, CAM.fy_px, CAM.cy_px], [0, 0, 1.0]])
TEX_PX_M = 0.002  # texture resolution: 2 mm per texture pixel


def blob_texture(
    seed: int, size: int = 2000, n_blobs: int = 900
) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
    """A plane texture of random elliptical blobs on a smooth background, and the blob centres (texture px)."""
    rng = np.random.default_rng(seed)
    bg = cv2.GaussianBlur(rng.uniform(60, 190, (size // 50, size // 50)).astype(np.float32), (0, 0), 1.0)
    tex = cv2.resize(bg, (size, size), interpolation=cv2.INTER_CUBIC)
    centres: list[list[int]] = []
    for _ in range(n_blobs):
        c = rng.uniform(30, size - 30, 2)
        if centres and np.min(np.linalg.norm(np.asarray(centres) - c, axis=1)) < 55:
            continue
        axes = (int(rng.uniform(9, 22)), int(rng.uniform(9, 22)))
        grey = float(rng.choice([rng.uniform(0, 40), rng.uniform(215, 255)]))
        cv2.ellipse(
            tex, (int(c[0]), int(c[1])), axes, float(rng.uniform(0, 180)), 0, 360, grey, -1, cv2.LINE_8
        )
        centres.append([int(c[0]), int(c[1])])
    return np.clip(tex, 0, 255).astype(np.uint8), np.asarray(centres, dtype=np.float64)


def plane_pose(depth_m: float, tilt_deg: float, size: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rotation and origin (left camera frame) of a textured plane: texture px -> plane -> camera."""
    th = np.radians(tilt_deg)
    rot = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    half = 0.5 * size * TEX_PX_M
    origin = np.array([0.0, 0.0, depth_m]) - rot @ np.array([half, half, 0.0])
    return rot, origin


def texture_to_camera(
    tex_px: NDArray[np.float64], rot: NDArray[np.float64], origin: NDArray[np.float64]
) -> NDArray[np.float64]:
    st = np.c_[tex_px * TEX_PX_M, np.zeros(len(tex_px))]
    return st @ rot.T + origin


def render(tex: NDArray[np.uint8], rot: NDArray[np.float64], origin: NDArray[np.float64], cam_x_m: float,
           noise: float, rng: np.random.Generator) -> NDArray[np.uint8]:  # fmt: skip
    """Image of the plane by a camera at x = cam_x_m (rectified rig: same orientation)."""
    t = origin - np.array([cam_x_m, 0.0, 0.0])
    a = np.array([[TEX_PX_M, 0, 0], [0, TEX_PX_M, 0], [0, 0, 1.0]])
    hom = K @ np.c_[rot[:, 0], rot[:, 1], t] @ a
    # Blur the texture to the image's sampling rate before warping (anti-aliasing).
    scale = CAM.fx_px * TEX_PX_M / origin[2]
    smooth = cv2.GaussianBlur(tex, (0, 0), max(0.5, 0.5 / scale))
    img = cv2.warpPerspective(smooth, hom, (W, H), flags=cv2.INTER_LINEAR, borderValue=128)
    return np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)


def rendered_pair(seed: int, depth_m: float = 2.0, tilt_deg: float = 0.0, noise: float = 2.0):
    tex, centres = blob_texture(seed)
    rot, origin = plane_pose(depth_m, tilt_deg, tex.shape[0])
    rng = np.random.default_rng(seed + 1)
    left = render(tex, rot, origin, 0.0, noise, rng)
    right = render(tex, rot, origin, CAM.baseline_m, noise, rng)
    return left, right, texture_to_camera(centres, rot, origin)


def project(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return (points @ K.T)[:, :2] / points[:, 2:3]


# ------------------------------------------------------------------------------------------------------------
# End to end on rendered planes
# ------------------------------------------------------------------------------------------------------------


def _associate(lm_center: NDArray[np.float64], truth_uv: NDArray[np.float64], tol_px: float = 2.0) -> tuple:
    dist = np.linalg.norm(lm_center[:, None, :] - truth_uv[None, :, :], axis=2)
    j = np.argmin(dist, axis=1)
    ok = dist[np.arange(len(j)), j] < tol_px
    return np.nonzero(ok)[0], j[ok]


def _blob_errors(seed: int, depth_m: float, tilt_deg: float, cfg: StereoConfig | None = None):
    """Landmarks of a rendered plane associated with the true blob centres: (landmarks, index, truth)."""
    left, right, blobs_cam = rendered_pair(seed=seed, depth_m=depth_m, tilt_deg=tilt_deg)
    lm = match_and_triangulate(left, right, CAM, cfg)
    i, j = _associate(lm.center_px, project(blobs_cam))
    return lm, i, blobs_cam[j]


@pytest.mark.parametrize(("depth_m", "tilt_deg"), [(2.0, 0.0), (2.5, 35.0)])
def test_rendered_plane_disparity(depth_m: float, tilt_deg: float) -> None:
    lm, i, truth = _blob_errors(3, depth_m, tilt_deg)
    assert len(lm) >= 150
    assert i.size >= 0.8 * len(lm)  # most landmarks are the blobs (the rest: background structure)
    true_d = CAM.fx_px * CAM.baseline_m / truth[:, 2]
    assert np.median(np.abs(lm.disparity_px[i] - true_d)) < 0.1
    assert np.mean(np.abs(lm.disparity_px[i] - true_d) < 1.0) > 0.97


@pytest.mark.parametrize(("depth_m", "tilt_deg"), [(2.0, 0.0), (2.5, 35.0)])
def test_row_search_finds_the_left_regions_in_the_right_image(depth_m: float, tilt_deg: float) -> None:
    """``right_regions="search"``: one detection per pair, each left region found along its row; the rendered
    planes' disparities as accurate as with two detections, and at least as many landmarks."""
    cfg = StereoConfig(right_regions="search", parallel_detect=False)
    lm, i, truth = _blob_errors(3, depth_m, tilt_deg, cfg)
    both, _, _ = _blob_errors(3, depth_m, tilt_deg)
    assert len(lm) >= max(150, len(both))
    assert i.size >= 0.8 * len(lm)
    true_d = CAM.fx_px * CAM.baseline_m / truth[:, 2]
    assert np.median(np.abs(lm.disparity_px[i] - true_d)) < 0.1
    assert np.mean(np.abs(lm.disparity_px[i] - true_d) < 1.0) > 0.97
    assert np.allclose(lm.right_center_px[:, 1], lm.center_px[:, 1])


def test_row_search_refuses_a_texture_repeated_along_the_row() -> None:
    """Identical discs every 24 px along the rows: every one matches several shifts equally well, and none
    may come back at a wrong disparity (true 10 px)."""
    img = np.full((H, W), 200, np.uint8)
    for y in range(40, H - 40, 60):
        for x in range(40, W - 40, 24):
            cv2.circle(img, (x, y), 6, 30, -1)
    rng = np.random.default_rng(0)
    left = np.clip(img + rng.normal(0, 1.0, img.shape), 0, 255).astype(np.uint8)
    right = np.clip(np.roll(img, -10, axis=1) + rng.normal(0, 1.0, img.shape), 0, 255).astype(np.uint8)
    for mode in ("search", "detect"):
        lm = match_and_triangulate(left, right, None, StereoConfig(right_regions=mode, parallel_detect=False))
        assert np.all(np.abs(lm.disparity_px - 10.0) < 0.5), (mode, np.unique(np.round(lm.disparity_px)))


def test_rendered_plane_nees_with_calibrated_pixel_noise() -> None:
    """With σ_u, σ_v, σ_d measured on one rendered plane, the 3-D errors on another
    are consistent with the propagated covariances: mean NEES within 20 % of 3 (same pose, new texture)."""
    lm, i, truth = _blob_errors(3, 2.5, 35.0)
    e_uv = lm.center_px[i] - project(truth)
    e_d = lm.disparity_px[i] - CAM.fx_px * CAM.baseline_m / truth[:, 2]
    su, sv = np.sqrt(np.mean(e_uv**2, axis=0))
    sd = float(np.sqrt(np.mean(e_d**2)))
    cfg = StereoConfig(sigma_u_px=float(su), sigma_v_px=float(sv), sigma_d_px=sd)
    lm2, i2, truth2 = _blob_errors(8, 2.5, 35.0, cfg)
    assert i2.size >= 100
    err = lm2.point_cam_m[i2] - truth2
    cov = lm2.point_cov_m2[i2]
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    nees = np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err)
    assert 3.0 * 0.8 <= np.mean(nees) <= 3.0 * 1.2, np.mean(nees)


def test_repeatability_over_consecutive_rendered_frames() -> None:
    """Frame t+1 = camera moved 5 cm forward-right and yawed 1°: ≥ 70 % of frame t's regions found again."""
    tex, _ = blob_texture(seed=4)
    rot, origin = plane_pose(2.0, 20.0, tex.shape[0])
    rng = np.random.default_rng(5)
    img0 = render(tex, rot, origin, 0.0, 2.0, rng)
    yaw = np.radians(1.0)
    r_c1_c0 = np.array([[np.cos(yaw), 0, -np.sin(yaw)], [0, 1, 0], [np.sin(yaw), 0, np.cos(yaw)]])
    t_c1_c0 = np.array([-0.03, 0.0, -0.04])
    rot1, origin1 = r_c1_c0 @ rot, r_c1_c0 @ origin + t_c1_c0
    img1 = render(tex, rot1, origin1, 0.0, 2.0, rng)
    r0, r1 = detect_regions(img0), detect_regions(img1)
    # Ground-truth homography frame 0 -> frame 1 through the plane.
    a = np.array([[TEX_PX_M, 0, 0], [0, TEX_PX_M, 0], [0, 0, 1.0]])
    h0 = K @ np.c_[rot[:, 0], rot[:, 1], origin] @ a
    h1 = K @ np.c_[rot1[:, 0], rot1[:, 1], origin1] @ a
    h01 = h1 @ np.linalg.inv(h0)
    xh = np.c_[r0.center_px, np.ones(len(r0))] @ h01.T
    c01 = xh[:, :2] / xh[:, 2:3]
    jac = (h01[None, :2, :2] - c01[:, :, None] * h01[None, 2:3, :2]) / xh[:, 2, None, None]
    s01 = jac @ r0.shape_px2 @ np.transpose(jac, (0, 2, 1))
    inside = (c01[:, 0] > 20) & (c01[:, 0] < W - 20) & (c01[:, 1] > 20) & (c01[:, 1] < H - 20)
    found = 0
    for k in np.nonzero(inside)[0]:
        near = np.linalg.norm(r1.center_px - c01[k], axis=1) < 5
        if near.any():
            iou = ellipse_iou(np.repeat(c01[k : k + 1], near.sum(), 0), np.repeat(s01[k : k + 1], near.sum(), 0),
                              r1.center_px[near], r1.shape_px2[near])  # fmt: skip
            found += bool(np.max(iou) >= 0.6)
    assert inside.sum() >= 60
    assert found / inside.sum() >= 0.7


# ------------------------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------------------------


def test_flat_and_black_images_give_no_landmarks() -> None:
    black = np.zeros((H, W), np.uint8)
    grey = np.full((H, W), 128, np.uint8)
    assert len(match_and_triangulate(black, black, CAM)) == 0
    assert len(match_and_triangulate(grey, grey, None)) == 0


def test_different_sizes_raise_input_error() -> None:
    with pytest.raises(InputError, match="640x480 but right image is 320x240"):
        match_and_triangulate(np.zeros((480, 640), np.uint8), np.zeros((240, 320), np.uint8), CAM)


@pytest.mark.parametrize("field", ["fx_px", "cy_px", "baseline_m"])
def test_non_finite_rig_values_raise(field: str) -> None:
    with pytest.raises(CalibrationError, match=field):
        replace(CAM, **{field: float("nan")})
    with pytest.raises(CalibrationError):
        replace(CAM, baseline_m=0.0)


def test_bad_config_raises() -> None:
    with pytest.raises(ConfigError):
        StereoConfig(refine="magic")
    with pytest.raises(ConfigError):
        StereoConfig(min_disparity_px=10, max_disparity_px=5)
    with pytest.raises(ConfigError, match="right_regions must be one of"):
        StereoConfig(right_regions="guess")
    with pytest.raises(ConfigError, match="search_level"):
        StereoConfig(search_grid=1)


def test_check_rectified_flags_vertical_offset() -> None:
    left, right, _ = rendered_pair(seed=6)
    assert check_rectified(left, right).rectified
    shifted = np.roll(right, 9, axis=0)
    res = check_rectified(left, shifted)
    assert not res.rectified
    assert 8.0 < res.median_abs_dy_px < 10.0
    assert "NOT rectified" in res.message


def test_frontend_is_reusable_and_reports_timings() -> None:
    left, right, _ = rendered_pair(seed=7)
    with StereoFrontend(CAM, expected_pairs=2) as fe:
        a = fe.process(left, right)
        b = fe.process(left, right)
    np.testing.assert_array_equal(a.landmarks.disparity_px, b.landmarks.disparity_px)
    assert set(a.timings_ms) >= {"detect_left", "detect_right", "describe", "match", "triangulate", "total"}
    lm = a.landmarks
    assert lm.descriptor.dtype == np.float32 and lm.descriptor.shape == (len(lm), 128)
    assert np.all((lm.quality >= 0) & (lm.quality <= 1))
    np.testing.assert_allclose(lm.right_center_px[:, 0], lm.center_px[:, 0] - lm.disparity_px)


def test_cli_landmarks_writes_csv_and_overlay(tmp_path) -> None:
    from typer.testing import CliRunner

    from vision_submaps.camera.opencv_yaml import write_rig
    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.cli import app

    left, right, _ = rendered_pair(seed=9)
    cv2.imwrite(str(tmp_path / "l.png"), left)
    cv2.imwrite(str(tmp_path / "r.png"), right)
    rig_file = write_rig(
        tmp_path / "rig.yaml", StereoRig.rectified(W, H, CAM.fx_px, CAM.baseline_m, CAM.cx_px, CAM.cy_px)
    )
    runner = CliRunner()
    args = ["landmarks", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "--out", str(tmp_path / "out")]
    res = runner.invoke(app, [*args, "--rig", str(rig_file)])
    assert res.exit_code == 0, res.output
    rows = np.genfromtxt(tmp_path / "out" / "landmarks.csv", delimiter=",", names=True)
    assert {"x_px", "y_px", "disparity_px", "major_px", "minor_px", "angle_deg", "X_m", "Y_m", "Z_m"} <= set(
        rows.dtype.names or ()
    )
    assert rows.size >= 100
    # The plane is 2 m away; its blobs triangulate there.
    assert abs(np.median(rows["Z_m"]) - 2.0) < 0.02
    assert cv2.imread(str(tmp_path / "out" / "overlay.png")).shape == (H, 2 * W, 3)
    # Existing output without --overwrite is an error; without a rig only disparities are written.
    assert runner.invoke(app, args).exit_code == 1
    res = runner.invoke(app, [*args, "--overwrite"])
    assert res.exit_code == 0, res.output
    header = (tmp_path / "out" / "landmarks.csv").read_text().splitlines()[0]
    assert "disparity_px" in header and "Z_m" not in header
    # A size mismatch is one clear error line.
    cv2.imwrite(str(tmp_path / "small.png"), right[:240, :320])
    res = runner.invoke(app, ["landmarks", str(tmp_path / "l.png"), str(tmp_path / "small.png"), "--out",
                              str(tmp_path / "o2")])  # fmt: skip
    assert res.exit_code == 1 and "640x480 but right image is 320x240" in res.output


@pytest.mark.slow
def test_synthetic_world_disparity_and_repeatability() -> None:
    """On a bundled synthetic world (renderer with depth ground truth): disparities match f·b/z at the region
    centres, and ≥ 70 % of the regions of frame t are found again in frame t+1 (projected with GT depth and
    pose)."""
    from vision_submaps.synthetic.camera import CameraConfig, camera_poses
    from vision_submaps.synthetic.render import render_stereo_pair
    from vision_submaps.synthetic.scene import build_scene
    from vision_submaps.synthetic.world_file import load_world

    world = load_world("studio")
    cam = CameraConfig()
    scene = build_scene(world)
    _, poses = camera_poses(world.trajectories[0], cam)
    stereo_cam = StereoCamera(
        cam.focal_px, cam.focal_px, cam.cx, cam.cy, cam.baseline_m, cam.width, cam.height
    )
    k_mat = np.array([[cam.focal_px, 0, cam.cx], [0, cam.focal_px, cam.cy], [0, 0, 1.0]])
    for k in (20, 120):
        left, right, depth = render_stereo_pair(scene, poses[k], cam, seed=k)
        nxt, _, _ = render_stereo_pair(scene, poses[k + 1], cam, seed=k + 1)
        with StereoFrontend(stereo_cam, expected_pairs=1) as fe:
            lm = fe.process(left, right).landmarks
        u = np.round(lm.center_px).astype(int)
        true_d = cam.focal_px * cam.baseline_m / depth[u[:, 1], u[:, 0]].astype(np.float64)
        err = np.abs(lm.disparity_px - true_d)
        assert len(lm) >= 30
        assert np.median(err) < 0.15 and np.mean(err < 1.0) > 0.95
        a, b = detect_regions(left), detect_regions(nxt)
        ua = np.round(a.center_px).astype(int)
        z = depth[ua[:, 1], ua[:, 0]].astype(np.float64)
        p_cam = (np.c_[a.center_px, np.ones(len(a))] @ np.linalg.inv(k_mat).T) * z[:, None]
        t_next = np.linalg.inv(poses[k + 1]) @ poses[k]
        p_next = p_cam @ t_next[:3, :3].T + t_next[:3, 3]
        uv = (p_next @ k_mat.T)[:, :2] / p_next[:, 2:3]
        inside = (
            np.isfinite(z) & (uv[:, 0] > 10) & (uv[:, 0] < W - 10) & (uv[:, 1] > 10) & (uv[:, 1] < H - 10)
        )
        dist = np.linalg.norm(uv[:, None, :] - b.center_px[None, :, :], axis=2)
        j = np.argmin(dist, axis=1)
        same = (dist[np.arange(len(a)), j] < 2.0) & (np.abs(np.log(a.area_px / b.area_px[j])) < np.log(1.5))
        assert inside.sum() >= 30
        assert np.mean(same[inside]) >= 0.7


def test_worker_process_and_two_threads_give_the_serial_result_and_step_timings() -> None:
    # The right image in a worker process (the default) or in a second thread: the NCC refinement of many
    # matches (>= 64) is split between the two, with the same output as one thread doing everything.
    left, right, _ = rendered_pair(seed=3)
    with StereoFrontend(CAM) as fe:
        early = fe.process(left, right)  # most likely before the worker has started: the thread serves it
        assert fe.wait_for_worker()
        par = fe.process(left, right)
        again = fe.process(
            right[:, ::-1].copy(), left[:, ::-1].copy()
        )  # a second pair through the same worker
    with StereoFrontend(CAM, StereoConfig(right_in_process=False)) as fe:
        thr = fe.process(left, right)
    with StereoFrontend(CAM, StereoConfig(parallel_detect=False)) as fe:
        ser = fe.process(left, right)
        ser_again = fe.process(right[:, ::-1].copy(), left[:, ::-1].copy())
    assert len(par.landmarks) >= 64 and len(again.landmarks) >= 64
    for name in ("center_px", "disparity_px", "point_cam_m", "point_cov_m2", "descriptor", "quality"):
        np.testing.assert_array_equal(getattr(par.landmarks, name), getattr(ser.landmarks, name))
        np.testing.assert_array_equal(getattr(early.landmarks, name), getattr(ser.landmarks, name))
        np.testing.assert_array_equal(getattr(thr.landmarks, name), getattr(ser.landmarks, name))
        np.testing.assert_array_equal(getattr(again.landmarks, name), getattr(ser_again.landmarks, name))
    steps = {f"{side}_{k}" for side in ("left", "right") for k in ("mser", "moments", "filters", "suppress")}
    steps |= {"left_patches", "left_sift", "right_patches", "right_sift", "match_descriptors", "match_ncc"}
    assert steps <= set(par.timings_ms)
    # The sub-steps are CPU time of the thread that ran the enclosing step: they add up to at most that step.
    t = par.timings_ms
    for side in ("left", "right"):
        parts = sum(t[f"{side}_{k}"] for k in ("mser", "moments", "filters", "suppress"))
        assert 0.5 * t[f"detect_{side}"] <= parts <= t[f"detect_{side}"] + 0.5
    described = t["left_patches"] + t["left_sift"] + t["right_patches"] + t["right_sift"]
    assert 0.5 * t["describe"] <= described <= t["describe"] + 0.5
    assert par.timings_ms["left_mser"] > 0.0


def test_a_prefetched_pair_gives_the_same_landmarks_and_keypoints() -> None:
    """The next pair's right image detected ahead of its pair, and its corner keypoints found there when the pair
    gets them: same landmarks and keypoints as without; a prefetch of other images, or made under other
    settings, is dropped."""
    left, right, _ = rendered_pair(seed=3)
    left2, right2 = right[:, ::-1].copy(), left[:, ::-1].copy()
    with StereoFrontend(CAM, StereoConfig(parallel_detect=False)) as fe:
        assert not fe.prefetch(left, right)  # no worker process: nothing to send
        ser = fe.process(left, right)
        fe.keypoints_next = True
        ser_kp = fe.process(left, right)
        ser2 = fe.process(left2, right2)
    with StereoFrontend(CAM) as fe:
        assert fe.wait_for_worker()
        assert fe.prefetch(left, right) and not fe.prefetch(left, right)  # one pending prefetch at a time
        pre = fe.process(left, right)
        fe.keypoints_next = True
        assert fe.prefetch(left, right)
        pre_kp = fe.process(left, right)
        assert not fe.prefetch(left, right[:, :-2].copy())  # not a pair: process reports it
        assert fe.prefetch(left, right)  # other images: dropped, the pair's own images are processed
        wrong = fe.process(left2, right2)
        assert fe.prefetch(left2, right2)
        fe.sparse_scene = True  # the pair now gets other settings than the prefetch had: dropped
        other = fe.process(left2, right2)
        fe.keypoints_next = False
        assert fe.prefetch(left, right)
        fe.keypoints_next = True  # keypoints now wanted, not found ahead: dropped
        late_kp = fe.process(left, right)
    assert len(pre.landmarks) >= 64
    assert pre.timings_ms["right_prefetched"] == 1.0 and pre_kp.timings_ms["right_prefetched"] == 1.0
    for dropped in (wrong, other, late_kp):
        assert dropped.timings_ms["right_prefetched"] == 0.0
    assert other.timings_ms["sparse_scene"] == 1.0
    for name in ("center_px", "disparity_px", "point_cam_m", "descriptor", "quality"):
        np.testing.assert_array_equal(getattr(pre.landmarks, name), getattr(ser.landmarks, name))
        np.testing.assert_array_equal(getattr(pre_kp.landmarks, name), getattr(ser_kp.landmarks, name))
        np.testing.assert_array_equal(getattr(wrong.landmarks, name), getattr(ser2.landmarks, name))
    assert pre.keypoints is None and ser_kp.keypoints is not None and len(ser_kp.keypoints) >= 50
    for got in (pre_kp.keypoints, late_kp.keypoints):
        assert got is not None
        np.testing.assert_array_equal(got.z_px, ser_kp.keypoints.z_px)
        np.testing.assert_array_equal(got.descriptor, ser_kp.keypoints.descriptor)
    assert len(other.regions_right) > len(ser2.regions_right)  # detected with the sparse-scene settings


def test_closing_with_a_prefetch_pending_does_not_wait_for_the_worker() -> None:
    """A prefetch whose reply is never taken (a run that stops after sending it): close reads it, so the worker,
    which writes its reply before it reads the end of its input, is not left blocked on a full pipe."""
    import time

    rng = np.random.default_rng(0)
    busy = np.full((480, 640), 128, np.uint8)  # a grid of about 1500 dark and bright dots
    for y in range(8, 476, 14):
        for x in range(8, 636, 14):
            cv2.circle(busy, (x, y), int(rng.integers(3, 6)), int(rng.choice([30, 60, 200, 230])), -1)
    fe = StereoFrontend(CAM)
    try:
        assert fe.wait_for_worker() and fe._worker is not None
        assert len(detect_regions(busy, fe.cfg.regions)) >= 1000  # a reply larger than a pipe's buffer
        proc = fe._worker._proc
        assert proc is not None and fe.prefetch(busy, busy)
        t0 = time.perf_counter()
    finally:
        fe.close()
    assert time.perf_counter() - t0 < 5.0 and proc.poll() == 0


def test_a_worker_reply_left_unread_is_dropped_at_the_next_request() -> None:
    """A caller that stopped between a request and its result (an error in between) does not get that reply
    as the answer to its next request."""
    left, right, _ = rendered_pair(seed=3)
    with StereoFrontend(CAM) as fe:
        assert fe.wait_for_worker() and fe._worker is not None
        fe._worker.detect(right[:, ::-1].copy(), fe.cfg.regions)  # its reply is never taken
        regions, _, _ = fe._worker.detect(right, fe.cfg.regions)()
    expected = detect_regions(right, StereoConfig().regions)
    np.testing.assert_array_equal(regions.center_px, expected.center_px)


def test_a_dead_worker_process_is_reported() -> None:
    left, right, _ = rendered_pair(seed=4)
    fe = StereoFrontend(CAM)
    try:
        assert fe.wait_for_worker() and fe._worker is not None
        proc = fe._worker._proc
        assert proc is not None
        proc.kill()
        proc.wait()
        with pytest.raises(VisionSubmapsError, match="worker process ended unexpectedly"):
            fe.process(left, right)
    finally:
        fe.close()


@pytest.mark.parametrize("executable", ["/nonexistent/python", "/bin/false"])
def test_a_worker_process_that_cannot_start_leaves_the_thread(
    executable: str, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """A worker that cannot be started, or dies while starting, is reported once; the thread does its work."""
    import sys

    left, right, _ = rendered_pair(seed=5)
    with StereoFrontend(CAM, StereoConfig(parallel_detect=False)) as fe:
        ser = fe.process(left, right)
    monkeypatch.setattr(sys, "executable", executable)
    with caplog.at_level("WARNING"), StereoFrontend(CAM) as fe:
        assert not fe.wait_for_worker(timeout_s=5.0)
        got = fe.process(left, right)
    assert any("worker process" in r.getMessage() and "thread" in r.getMessage() for r in caplog.records)
    np.testing.assert_array_equal(got.landmarks.disparity_px, ser.landmarks.disparity_px)


def test_sparse_scenes_switch_to_finer_detection_with_hysteresis() -> None:
    """A pair with few regions makes the next pairs use ``sparse_regions`` (more regions, in both images and in
    every parallel mode alike); a rich pair switches back once it keeps ``sparse_exit`` x ``sparse_below``."""
    rng = np.random.default_rng(5)
    sparse_l, sparse_r, _ = rendered_pair(seed=6)
    # Faint blobs: the contrast lowered around the mid grey, so that most fail the default stability test.
    sparse_l = (128 + (sparse_l.astype(np.float64) - 128) * 0.15 + rng.normal(0, 1.5, sparse_l.shape)).astype(
        np.uint8
    )
    sparse_r = (128 + (sparse_r.astype(np.float64) - 128) * 0.15 + rng.normal(0, 1.5, sparse_r.shape)).astype(
        np.uint8
    )
    rich_l, rich_r, _ = rendered_pair(seed=7)
    cfg = StereoConfig(contrast=ContrastConfig(enabled=False))  # else the faint pair is stretched back
    n_default = len(detect_regions(sparse_l, cfg.regions))
    n_sparse = len(detect_regions(sparse_l, cfg.sparse_regions))
    assert 20 <= n_default < cfg.sparse_below and n_sparse >= 1.5 * n_default
    results = {}
    for name, mode in (
        ("worker", cfg),
        ("thread", replace(cfg, right_in_process=False)),
        ("serial", replace(cfg, parallel_detect=False)),
    ):
        with StereoFrontend(CAM, mode) as fe:
            if name == "worker":
                assert fe.wait_for_worker()
            first = fe.process(sparse_l, sparse_r)
            assert len(first.regions_left) == n_default and fe.sparse_scene
            second = fe.process(sparse_l, sparse_r)
            assert len(second.regions_left) == n_sparse and second.timings_ms["sparse_scene"] == 1.0
            assert len(second.regions_right) > len(first.regions_right)
            # Above sparse_below but below sparse_exit x sparse_below: the finer detection stays on.
            assert cfg.sparse_below <= n_sparse < cfg.sparse_exit * cfg.sparse_below and fe.sparse_scene
            rich = fe.process(rich_l, rich_r)
            assert len(rich.regions_left) >= cfg.sparse_exit * cfg.sparse_below and not fe.sparse_scene
            results[name] = second
    for name in ("center_px", "disparity_px", "descriptor"):
        np.testing.assert_array_equal(
            getattr(results["worker"].landmarks, name), getattr(results["serial"].landmarks, name)
        )
        np.testing.assert_array_equal(
            getattr(results["thread"].landmarks, name), getattr(results["serial"].landmarks, name)
        )
    with StereoFrontend(CAM, replace(cfg, sparse_below=0, parallel_detect=False)) as fe:
        fe.process(sparse_l, sparse_r)
        assert not fe.sparse_scene and len(fe.process(sparse_l, sparse_r).regions_left) == n_default


def test_a_front_end_expecting_few_pairs_starts_no_worker_process() -> None:
    """The worker process is started for runs of at least WORKER_MIN_PAIRS pairs (or an unknown number); a
    shorter one processes the right image in the second thread (the same landmarks as the worker's:
    test_worker_process_and_two_threads_give_the_serial_result_and_step_timings)."""
    from vision_submaps.frontend.stereo import WORKER_MIN_PAIRS

    left, right, _ = rendered_pair(seed=3)
    with StereoFrontend(CAM, expected_pairs=WORKER_MIN_PAIRS - 1) as few:
        assert few._worker is None and few._pool is not None and not few.wait_for_worker(0.1)
        assert len(few.process(left, right).landmarks) >= 64
    with StereoFrontend(CAM, expected_pairs=WORKER_MIN_PAIRS) as many:
        assert many._worker is not None
        proc = many._worker._proc
        ready = many._worker._ready.is_set()
    # Closed before it said it was ready (it had no request yet): stopped at once, not after its imports.
    assert proc is not None and proc.returncode == (0 if ready else -signal.SIGKILL)
