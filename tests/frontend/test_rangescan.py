"""Dense-stereo range scans against known depth: a textured wall, rendered floors, a tilted camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vision_submaps.areas.config import FreeSpaceConfig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import ConfigError, InputError
from vision_submaps.frontend.config import RangeScanConfig
from vision_submaps.frontend.rangescan import (
    RangeScanner,
    dense_heights,
    floor_distance,
    range_scan,
)
from vision_submaps.synthetic.camera import CameraConfig


def _wall_pair(disparity_px: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel textured wall: the right image is the left one shifted by ``disparity_px``."""
    import cv2

    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (480, 640 + disparity_px)).astype(np.uint8), (0, 0), 1.5)
    left = np.ascontiguousarray(tex[:, :640])
    right = np.ascontiguousarray(tex[:, disparity_px : disparity_px + 640])
    return left, right


def test_range_scan_of_a_fronto_parallel_wall() -> None:
    rig = StereoRig.rectified(640, 480, focal_px=400.0, baseline_m=0.12)
    left, right = _wall_pair(16)  # z = f b / d = 3 m
    scan = range_scan(left, right, rig)
    assert scan.shape[1] == 3 and scan.shape[0] >= 100  # most of the 160 columns
    assert abs(float(np.median(scan[:, 2])) - 3.0) <= 0.06
    assert float(np.percentile(np.abs(scan[:, 2] - 3.0), 90)) <= 0.25
    # Bearings: x = (u - cx) z / f spans the visible part of the wall, left to right.
    assert np.all(np.diff(scan[:, 0]) > 0.0)
    assert float(scan[-1, 0]) > 1.5 and float(scan[0, 0]) < -0.5
    flat = np.full((480, 640), 128, np.uint8)
    assert range_scan(flat, flat, rig).shape == (0, 3)


def test_range_scan_rejects_bad_input_and_config() -> None:
    rig = StereoRig.rectified(640, 480, focal_px=400.0, baseline_m=0.12)
    with pytest.raises(InputError, match="one size"):
        range_scan(np.zeros((480, 640), np.uint8), np.zeros((240, 320), np.uint8), rig)
    with pytest.raises(ConfigError, match="block_px"):
        RangeScanConfig(block_px=4)
    with pytest.raises(ConfigError, match="free_margin"):
        FreeSpaceConfig(free_margin=1.0)


def test_front_end_cache_key_follows_the_scan_fields_only() -> None:
    """Cached front-end output (landmarks and scans) stays valid when only grid settings change."""
    from dataclasses import replace

    from vision_submaps.evaluation.experiments import frontend_key
    from vision_submaps.run.pipeline import PipelineConfig

    base = PipelineConfig()
    key = frontend_key(base)
    grid = base.areas.freespace
    assert frontend_key(replace(base, areas=replace(base.areas, freespace=replace(grid, cell_m=0.1)))) == key
    assert (
        frontend_key(replace(base, areas=replace(base.areas, freespace=replace(grid, heading_window_m=1.0))))
        == key
    )

    def scans(**changes: int) -> PipelineConfig:
        return replace(
            base, frontend=replace(base.frontend, rangescan=replace(base.frontend.rangescan, **changes))
        )

    assert frontend_key(scans(scale=2)) != key
    assert frontend_key(scans(every_frames=3)) != key


def _rendered_pairs(
    height_m: float, frames: tuple[int, ...], tilt_deg: float = 0.0
) -> tuple[list, CameraConfig, np.ndarray]:
    """Rendered pairs of office_corridor/room_to_corridor with the camera ``height_m`` above the floor, tilted
    down by ``tilt_deg``."""
    from vision_submaps.synthetic.camera import camera_poses
    from vision_submaps.synthetic.render import render_stereo_pair
    from vision_submaps.synthetic.scene import build_scene
    from vision_submaps.synthetic.world_file import load_world

    world = load_world("office_corridor")
    cam = CameraConfig(height_m=height_m, tilt_deg=tilt_deg)
    _, poses = camera_poses(world.trajectory("room_to_corridor"), cam)
    scene = build_scene(world)
    pairs = [render_stereo_pair(scene, poses[k], cam, seed=k) for k in frames]
    return pairs, cam, poses[list(frames)]


def _rendered_points(depth: np.ndarray, cam: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """The rendered depth's points (H, W, 3) in the camera frame (0 where nothing is seen) and where they exist."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    z = depth.astype(np.float64)
    finite = np.isfinite(z)
    zz = np.where(finite, z, 0.0)
    p_cam = np.stack([(u - cam.cx) * zz / cam.focal_px, (v - cam.cy) * zz / cam.focal_px, zz], axis=-1)
    return p_cam, finite


def _true_scan_range(
    depth: np.ndarray, T_world_cam: np.ndarray, cam: CameraConfig, band_top_m: float
) -> np.ndarray:
    """Per column of the 4x reduced image: the nearest depth of a surface between 0.15 m above the floor and
    ``band_top_m`` (world heights), from the rendered depth (inf where there is none)."""
    p_cam, finite = _rendered_points(depth, cam)
    height = p_cam @ T_world_cam[:3, :3].T[:, 2] + T_world_cam[2, 3]
    wall = finite & (height >= 0.15) & (height <= band_top_m)
    zw = np.where(wall, p_cam[..., 2], np.inf)
    h, w = depth.shape
    return zw.reshape(h, w // 4, 4).min(axis=(0, 2))


def test_range_scanner_keeps_the_floor_out_of_the_band() -> None:
    # A camera 0.5 m above the floor: the configured band (0.6 m below the camera) holds the floor from 0.8 m
    # on, so the fixed-band scan ends on the floor in most bearings. The scanner finds the floor and keeps the
    # band above it; its scan then follows the walls and furniture, as the rendered depth has them.
    cfg = RangeScanConfig()
    pairs, cam, poses = _rendered_pairs(0.5, (30, 90, 150))
    rig = StereoRig.rectified(cam.width, cam.height, focal_px=cam.focal_px, baseline_m=cam.baseline_m)
    scanner = RangeScanner(rig, cfg)
    agree_scanner, agree_fixed = [], []
    for (left, right, depth), T in zip(pairs, poses, strict=True):
        floor = floor_distance(dense_heights(left, right, rig, cfg))
        assert abs(floor - 0.5) <= 0.06, floor
        truth = _true_scan_range(depth, T, cam, band_top_m=0.5 + cfg.band_above_m)
        for scan, agree in (
            (scanner.scan(left, right), agree_scanner),
            (range_scan(left, right, rig, cfg), agree_fixed),
        ):
            cols = np.round(scan[:, 0] * cam.focal_px / 4 / scan[:, 2] + (cam.cx + 0.5) / 4 - 0.5).astype(int)
            agree.append(np.abs(scan[:, 2] - truth[cols]) <= 0.15 * truth[cols])
    below, above = scanner.band_m()
    assert 0.25 <= below <= 0.31 and above == cfg.band_above_m  # 0.55 of the way down to the floor
    share_scanner = float(np.mean(np.concatenate(agree_scanner)))
    share_fixed = float(np.mean(np.concatenate(agree_fixed)))
    assert share_scanner >= 0.8, share_scanner
    assert share_fixed <= 0.5, share_fixed
    # Once no floor has been seen for surface_window scans, the configured band is back.
    flat = np.full_like(pairs[0][0], 128)
    for _ in range(cfg.surface_window):
        scanner.scan(flat, flat)
    assert scanner.band_m() == (cfg.band_below_m, cfg.band_above_m)


def test_range_scanner_leaves_the_band_of_a_camera_well_above_the_floor() -> None:
    # At the default 1.2 m the floor is farther down than the band reaches: the scans are the fixed band's.
    cfg = RangeScanConfig()
    pairs, cam, _ = _rendered_pairs(1.2, (30, 90, 150))
    rig = StereoRig.rectified(cam.width, cam.height, focal_px=cam.focal_px, baseline_m=cam.baseline_m)
    scanner = RangeScanner(rig, cfg)
    for left, right, _ in pairs:
        floor = floor_distance(dense_heights(left, right, rig, cfg))
        assert abs(floor - 1.2) <= 0.08, floor
        np.testing.assert_array_equal(scanner.scan(left, right), range_scan(left, right, rig, cfg))
    assert scanner.band_m() == (cfg.band_below_m, cfg.band_above_m)
    flat = np.full((480, 640), 128, np.uint8)
    assert math.isnan(floor_distance(dense_heights(flat, flat, rig, cfg)))
    with pytest.raises(ConfigError, match="surface_band_frac"):
        RangeScanConfig(surface_band_frac=0.0)


def _agreement_by_bearing(
    scan: np.ndarray, depth: np.ndarray, T_world_cam: np.ndarray, cam: CameraConfig, lo_m: float, hi_m: float
) -> np.ndarray:
    """Per scan point: whether its floor-plan range is within 15 % of the rendered depth's nearest surface with
    a world height in [lo_m, hi_m] at the same floor-plan bearing (1° bins)."""
    p_cam, finite = _rendered_points(depth, cam)
    R = T_world_cam[:3, :3]
    p_w = p_cam.reshape(-1, 3) @ R.T
    height = p_w[:, 2] + T_world_cam[2, 3]
    wall = finite.reshape(-1) & (height >= lo_m) & (height <= hi_m)
    heading = np.arctan2(R[1, 2], R[0, 2])  # the optical axis on the floor plan

    def bins(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        bearing = np.degrees(np.angle(np.exp(1j * (np.arctan2(q[:, 1], q[:, 0]) - heading))))
        return np.floor(bearing).astype(int) + 90, np.hypot(q[:, 0], q[:, 1])

    b_true, r_true = bins(p_w[wall])
    nearest = np.full(181, np.inf)
    np.minimum.at(nearest, np.clip(b_true, 0, 180), r_true)
    b_scan, r_scan = bins(scan @ R.T)
    ref = nearest[np.clip(b_scan, 0, 180)]
    return np.abs(r_scan - ref) <= 0.15 * ref


def test_range_scanner_levels_the_scans_of_a_tilted_camera() -> None:
    # A camera 1.2 m high looking 20° down: along its image-down axis the band holds the floor from about 1.6 m
    # ahead. The scanner finds the tilt from the floor, measures heights along the floor's normal and levels
    # the points; its scans then follow the walls on the floor plan as the rendered depth has them.
    from vision_submaps.frontend.rangescan import floor_tilt

    cfg = RangeScanConfig()
    frames = tuple(range(30, 151, 10))  # 13 pairs: the scanner trusts a tilt once 10 scans agree on it
    pairs, cam, poses = _rendered_pairs(1.2, frames, tilt_deg=20.0)
    rig = StereoRig.rectified(cam.width, cam.height, focal_px=cam.focal_px, baseline_m=cam.baseline_m)
    scanner = RangeScanner(rig, cfg)
    band = (1.2 - cfg.band_below_m, 1.2 + cfg.band_above_m)
    agree_scanner, agree_fixed = [], []
    for k, ((left, right, depth), T) in enumerate(zip(pairs, poses, strict=True)):
        tilt = math.degrees(floor_tilt(dense_heights(left, right, rig, cfg)))
        assert abs(tilt - 20.0) <= 2.5, (frames[k], tilt)
        scan = scanner.scan(left, right)
        assert (scanner.tilt_rad() == 0.0) == (k < 9)  # level until the tenth scan
        if k >= len(frames) - 3:
            agree_scanner.append(_agreement_by_bearing(scan, depth, T, cam, *band))
            agree_fixed.append(_agreement_by_bearing(range_scan(left, right, rig, cfg), depth, T, cam, *band))
    assert abs(math.degrees(scanner.tilt_rad()) - 20.0) <= 1.5
    share_scanner = float(np.mean(np.concatenate(agree_scanner)))
    share_fixed = float(np.mean(np.concatenate(agree_fixed)))
    assert share_scanner >= 0.8, share_scanner
    assert share_fixed <= 0.5, share_fixed
    # A level camera's small wobble is no tilt: its scans stay those of the image-down band.
    level, _, _ = _rendered_pairs(1.2, (30, 90), tilt_deg=0.0)
    scanner = RangeScanner(rig, cfg)
    for left, right, _ in level:
        np.testing.assert_array_equal(scanner.scan(left, right), range_scan(left, right, rig, cfg))
    assert scanner.tilt_rad() == 0.0
