"""Tests of the map stage on simulated stereo landmarks: a box room opening into a corridor.

The simulation (here, not in the package): random 3D points on the walls, floor and ceiling of a room and a
corridor joined by an opening, with line-of-sight occlusion by the walls; a smooth camera path from the room
into the corridor; stereo pixels with Gaussian noise; each point detected with a fixed probability per frame;
random per-point descriptors with small per-observation noise, a share of points with a near-identical
descriptor (repeated texture), and unmatched clutter. Ground-truth identities are kept aside for the checks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.stats import chi2
from threadpoolctl import threadpool_limits

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import VisionSubmapsError
from vision_submaps.core.geometry import se3, se3_inverse, so3_log
from vision_submaps.core.types import StereoKeypoints, StereoLandmarks
from vision_submaps.mapping.config import MapperConfig
from vision_submaps.mapping.ekf import StereoEkf
from vision_submaps.mapping.mapper import LocalMapper
from vision_submaps.mapping.observation import observe, triangulate_stereo
from vision_submaps.mapping.records import MapFrame

CAM = StereoCamera(
    fx_px=400.0, fy_px=400.0, cx_px=319.5, cy_px=239.5, baseline_m=0.12, width_px=640, height_px=480
)
ROOM = (np.array([0.0, 0.0, 0.0]), np.array([6.0, 5.0, 2.8]))  # world boxes (min, max), z up, metres
CORRIDOR = (np.array([6.0, 2.0, 0.0]), np.array([18.0, 3.6, 2.8]))
FULL_PATH_FRAMES = 240


@pytest.fixture(autouse=True)
def _single_blas_thread() -> Iterator[None]:
    with threadpool_limits(1):
        yield


# -- simulation ----------------------------------------------------------------------------------------------


def _inside(p: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    def box(b: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        return np.all((p >= b[0] - eps) & (p <= b[1] + eps), axis=-1)

    return box(ROOM) | box(CORRIDOR)


def _surface_points(rng: np.random.Generator, density_per_m2: float) -> np.ndarray:
    """Random points on the boundary of the union of the two boxes (the opening has none)."""
    pts = []
    for lo, hi in (ROOM, CORRIDOR):
        size = hi - lo
        for axis in range(3):
            for side in (0, 1):
                other = [a for a in range(3) if a != axis]
                area = size[other[0]] * size[other[1]]
                n = rng.poisson(density_per_m2 * area)
                p = lo + rng.uniform(0, 1, (n, 3)) * size
                p[:, axis] = lo[axis] if side == 0 else hi[axis]
                pts.append(p)
    p = np.vstack(pts)
    # Keep points on the outer boundary: a point just outside the surface must be outside the union.
    normal_offsets = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]) * 1e-3
    on_boundary = np.zeros(len(p), dtype=bool)
    for off in normal_offsets:
        on_boundary |= ~_inside(p + off, eps=0.0)
    interior_face = np.all([_inside(p + off, eps=0.0) for off in normal_offsets], axis=0)
    return p[on_boundary & ~interior_face]


def _trajectory(n_frames: int) -> list[np.ndarray]:
    """T_world_cam per frame: a loop in the room, then through the opening down the corridor (~21 m).

    The camera moves at a fixed ~8.7 cm per frame; ``FULL_PATH_FRAMES`` frames cover the whole path.
    """
    way = np.array(
        [
            [1.5, 1.2],
            [4.2, 1.0],
            [4.8, 3.2],
            [2.0, 3.8],
            [1.2, 2.6],
            [3.5, 2.8],
            [6.0, 2.8],
            [9.0, 2.8],
            [12.0, 2.75],
        ]
    )
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(way, axis=0), axis=1))])
    spline = CubicSpline(s, way, bc_type="natural")
    ts = np.arange(n_frames) * (s[-1] / (FULL_PATH_FRAMES - 1))  # same speed for any n_frames
    poses = []
    for i, t in enumerate(ts):
        x, y = spline(t)
        dx, dy = spline(t, 1)
        yaw = np.arctan2(dy, dx) + 0.15 * np.sin(0.07 * i)
        fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        down = np.array([0.0, 0.0, -1.0])
        right = np.cross(down, fwd)
        R = np.column_stack([right, down, fwd])  # camera axes (x right, y down, z forward) in the world
        poses.append(se3(R, [x, y, 1.4 + 0.05 * np.sin(0.05 * i)]))
    return poses


def _rootsift(hist: np.ndarray) -> np.ndarray:
    """RootSIFT of non-negative histograms (N, 128): square root of the L1-normalised histogram (unit L2)."""
    return np.sqrt(hist / hist.sum(axis=1, keepdims=True))


@dataclass
class SimFrame:
    landmarks: StereoLandmarks
    gt_id: np.ndarray  # (N,) index of the world point, -1 for clutter


def _make_frame(
    rng: np.random.Generator,
    T_world_cam: np.ndarray,
    points: np.ndarray,
    descriptors: np.ndarray,
    sigma_px: float,
    p_detect: float,
    n_clutter: int,
) -> SimFrame:
    z, _, _, c = observe(CAM, T_world_cam[:3, :3], T_world_cam[:3, 3], points)
    vis = (c[:, 2] > 0.3) & (c[:, 2] < 12.0)
    vis &= (z[:, 0] > 3) & (z[:, 0] < CAM.width_px - 4) & (z[:, 1] > 3) & (z[:, 1] < CAM.height_px - 4)
    vis &= z[:, 2] > 3
    idx = np.flatnonzero(vis)
    # Line of sight: the segment camera → point must stay inside the union of the boxes.
    cam_c = T_world_cam[:3, 3]
    ts = np.linspace(0.02, 0.97, 24)
    seg = cam_c[None, None, :] + ts[None, :, None] * (points[idx][:, None, :] - cam_c[None, None, :])
    idx = idx[np.all(_inside(seg), axis=1)]
    idx = idx[rng.uniform(size=len(idx)) < p_detect]
    zz = z[idx] + rng.normal(0, sigma_px, (len(idx), 3))
    # Clutter: spurious stereo matches with random pixels, disparities and descriptors.
    clutter = np.column_stack(
        [rng.uniform(5, 630, n_clutter), rng.uniform(5, 470, n_clutter), np.zeros(n_clutter)]
    )
    clutter[:, 2] = clutter[:, 0] - rng.uniform(3, 40, n_clutter)
    zz = np.vstack([zz, clutter])
    # Per-observation appearance change: multiplicative noise on the gradient histograms.
    hist = descriptors[idx] * np.exp(rng.normal(0, 0.5, (len(idx), 128)))
    desc = _rootsift(np.vstack([hist, rng.gamma(0.5, size=(n_clutter, 128))]))
    gt = np.concatenate([idx, -np.ones(n_clutter, dtype=np.int64)])
    perm = rng.permutation(len(gt))
    zz, desc, gt = zz[perm], desc[perm], gt[perm]
    return SimFrame(_stereo_landmarks(zz, desc, sigma_px, rng), gt)


def _stereo_landmarks(
    z: np.ndarray, desc: np.ndarray, sigma_px: float, rng: np.random.Generator, cam: StereoCamera = CAM
) -> StereoLandmarks:
    n = len(z)
    X, J = triangulate_stereo(cam, z) if n else (np.zeros((0, 3)), np.zeros((0, 3, 3)))
    r = rng.uniform(3, 12, n)
    return StereoLandmarks(
        center_px=z[:, :2].copy(),
        shape_px2=np.einsum("n,ij->nij", r**2, np.eye(2)),
        major_px=r,
        minor_px=r.copy(),
        angle_deg=np.zeros(n),
        disparity_px=z[:, 0] - z[:, 2],
        right_center_px=np.column_stack([z[:, 2], z[:, 1] + rng.normal(0, sigma_px, n)]),
        point_cam_m=X,
        point_cov_m2=sigma_px**2 * J @ J.transpose(0, 2, 1),
        descriptor=desc.astype(np.float32),
        quality=rng.uniform(0.2, 1.0, n),
    )


@dataclass
class Sim:
    frames: list[SimFrame]
    poses: list[np.ndarray]  # T_world_cam
    rate_hz: float


def simulate(
    seed: int,
    n_frames: int = 240,
    sigma_px: float = 0.5,
    p_detect: float = 0.6,
    n_clutter: int = 10,
    repeated_share: float = 0.15,
) -> Sim:
    rng = np.random.default_rng(seed)
    points = _surface_points(rng, density_per_m2=3.0)
    # Gradient histograms per point (RootSIFT of them: distances 0.7-0.9 between points, 0.2-0.3 between
    # two views of one point, like real region descriptors); twins copy another point's histogram.
    desc = rng.gamma(0.5, size=(len(points), 128))
    twins = rng.uniform(size=len(points)) < repeated_share
    n_twins = int(twins.sum())
    desc[twins] = desc[rng.integers(0, len(points), n_twins)] * np.exp(rng.normal(0, 0.3, (n_twins, 128)))
    poses = _trajectory(n_frames)
    frames = [_make_frame(rng, T, points, desc, sigma_px, p_detect, n_clutter) for T in poses]
    return Sim(frames, poses, rate_hz=10.0)


@dataclass
class RunStats:
    outputs: list[MapFrame]
    ate_rmse_m: float
    distance_m: float
    precision: float
    n_assoc: int
    nees: list[float]


def run_mapper(sim: Sim, config: MapperConfig, frames: range | None = None) -> RunStats:
    mapper = LocalMapper(CAM, config)
    frames = frames if frames is not None else range(len(sim.frames))
    T0_inv = se3_inverse(sim.poses[frames[0]])
    lm_gt: dict[int, int] = {}
    outputs, errors, nees = [], [], []
    correct = total = 0
    for i in frames:
        f = sim.frames[i]
        out = mapper.process(i, i / sim.rate_hz, f.landmarks)
        outputs.append(out)
        for lid, oi in zip(out.new_ids, out.new_obs_index, strict=True):
            lm_gt[int(lid)] = int(f.gt_id[oi])
        for lid, oi in zip(out.matched_ids, out.matched_obs_index, strict=True):
            total += 1
            correct += int(lm_gt[int(lid)] == int(f.gt_id[oi]) and f.gt_id[oi] >= 0)
        T_gt = T0_inv @ sim.poses[i]
        errors.append(out.T_map_cam[:3, 3] - T_gt[:3, 3])
        if i != frames[0]:
            e = np.concatenate(
                [so3_log(out.T_map_cam[:3, :3].T @ T_gt[:3, :3]), T_gt[:3, 3] - out.T_map_cam[:3, 3]]
            )
            nees.append(float(e @ np.linalg.solve(out.pose_cov, e)))
    pos = np.array([sim.poses[i][:3, 3] for i in frames])
    return RunStats(
        outputs=outputs,
        ate_rmse_m=float(np.sqrt(np.mean(np.sum(np.square(errors), axis=1)))),
        distance_m=float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))),
        precision=correct / max(total, 1),
        n_assoc=total,
        nees=nees,
    )


# -- tests ---------------------------------------------------------------------------------------------------


SIM_CONFIG = MapperConfig(pixel_sigma_px=0.5)  # the simulated pixel noise


@pytest.fixture(scope="module")
def room_corridor() -> tuple[Sim, RunStats]:
    sim = simulate(seed=7)
    with threadpool_limits(1):
        return sim, run_mapper(sim, SIM_CONFIG)


def test_room_to_corridor_accuracy_and_association(room_corridor: tuple[Sim, RunStats]) -> None:
    sim, stats = room_corridor
    assert stats.distance_m > 15.0
    assert stats.ate_rmse_m <= 0.01 * stats.distance_m, (
        f"ATE {stats.ate_rmse_m:.3f} m over {stats.distance_m:.1f} m"
    )
    assert stats.precision >= 0.99, f"association precision {stats.precision:.4f}"
    assert stats.n_assoc > 20 * len(sim.frames)
    # No tracking loss: every frame updates the map with several associations and none needs relocalisation.
    assert min(o.n_matched for o in stats.outputs[1:]) >= 6, "tracking loss"
    assert not any(o.predicted_only or o.recovered for o in stats.outputs)
    # Odometry fails only where the view holds few landmarks (the room corners); the filter bridges it.
    assert sum(o.vo_ok for o in stats.outputs[1:]) >= 0.85 * (len(sim.frames) - 1)


def test_outputs_are_finite_bounded_and_consistent(room_corridor: tuple[Sim, RunStats]) -> None:
    _, stats = room_corridor
    live: set[int] = set()
    for o in stats.outputs:
        for a in (o.T_map_cam, o.pose_cov, o.T_world_cam):
            assert np.all(np.isfinite(a))
        assert o.n_landmarks <= SIM_CONFIG.max_landmarks
        assert o.matched_ids.dtype == np.int64 and o.new_ids.dtype == np.int64
        assert set(o.matched_ids.tolist()) <= live  # only landmarks that exist are matched
        live |= set(o.new_ids.tolist())
        live -= set(o.removed_ids.tolist())
        assert len(live) == o.n_landmarks
        np.testing.assert_allclose(o.pose_cov, o.pose_cov.T, atol=1e-15)
    assert stats.outputs[0].n_matched == 0 and not stats.outputs[0].predicted_only
    assert np.any([len(o.removed_ids) for o in stats.outputs])


def test_pose_nees_of_the_full_stage() -> None:
    """Average pose NEES of the whole stage (odometry, association, map management) over 14 Monte Carlo runs.

    Checked against the two-sided 95 % χ²(6) bounds of the average over the runs, [4.32, 7.95]. The
    former design (Cartesian landmarks with ``recheck_init_cov``, the odometry covariance as prediction noise:
    ``inverse_depth=False, odometry_gates_only=False``) is overconfident on these runs (ANEES 8.11;
    docs/ekf.md, "Consistency").
    """
    runs = 14
    anees = []
    for r in range(runs):
        sim = simulate(seed=100 + r, n_frames=60)  # the room part of the path, before the loop closes
        anees.append(np.mean(run_mapper(sim, SIM_CONFIG).nees))
    lo, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    assert lo <= float(np.mean(anees)) <= hi, (
        f"ANEES {np.mean(anees):.2f} not in [{lo:.2f}, {hi:.2f}] ({anees})"
    )


def test_frame_without_landmarks_is_predicted_only_and_recovers() -> None:
    sim = simulate(seed=3, n_frames=40)
    for k in (20, 21, 22):
        sim.frames[k] = SimFrame(StereoLandmarks.empty(), np.zeros(0, dtype=np.int64))
    stats = run_mapper(sim, SIM_CONFIG)
    out = stats.outputs
    assert all(out[k].predicted_only and not out[k].vo_ok and out[k].n_matched == 0 for k in (20, 21, 22))
    assert np.trace(out[22].pose_cov) > np.trace(out[19].pose_cov)
    assert not out[23].vo_ok  # the previous frame is empty
    assert out[23].n_matched >= 10 and not out[23].predicted_only
    assert stats.ate_rmse_m < 0.05


def test_wrong_prediction_is_recovered_by_relocalisation() -> None:
    """A corrupted frame (all observations shifted, so odometry says 'jump') and a kidnapped camera."""
    sim = simulate(seed=4, n_frames=40)
    cfg = SIM_CONFIG
    mapper = LocalMapper(CAM, cfg)
    for i in range(25):
        mapper.process(i, i / sim.rate_hz, sim.frames[i].landmarks)
    # Kidnap: put the filter 0.6 m and 20° off with a small covariance; the next frame must relocalise.
    from vision_submaps.core.geometry import so3_exp

    mapper.ekf.set_pose(
        mapper.ekf.R @ so3_exp([0.0, 0.35, 0.0]), mapper.ekf.p + [0.6, 0.0, 0.0], 1e-6 * np.eye(6)
    )
    mapper._prev_frame = None  # no odometry for the next frame: constant velocity from the wrong pose
    out = mapper.process(25, 2.5, sim.frames[25].landmarks)
    T_gt = se3_inverse(sim.poses[0]) @ sim.poses[25]
    assert out.recovered
    assert np.linalg.norm(out.T_map_cam[:3, 3] - T_gt[:3, 3]) < 0.05
    assert out.n_matched >= 10


def test_new_local_map_and_switch_back() -> None:
    sim = simulate(seed=5, n_frames=60)
    mapper = LocalMapper(CAM, SIM_CONFIG)
    for i in range(30):
        mapper.process(i, i / sim.rate_hz, sim.frames[i].landmarks)
    T_map_cam = mapper.T_map_cam
    ids = mapper.landmark_ids()
    lm = mapper.landmarks()
    assert 0 < mapper.ekf.inverse_depth.sum() < len(ids)  # young in inverse depth, the others Cartesian
    carry = ids[::2]
    pos_before = mapper.landmark_positions()[::2]
    # Joint innovation covariance of the live filter (mixed parametrisations) over the landmarks in front.
    live = mapper.ekf
    in_front = np.flatnonzero(live.observe(CAM, np.arange(live.n_landmarks))[3][:, 2] > 0.5)
    assert len(in_front) >= 20
    meas_cov = SIM_CONFIG.pixel_sigma_px**2 * np.eye(3)
    z_live, Hp, Hm, _ = live.observe(CAM, in_front)
    S_live = live.joint_terms(in_front, Hp, Hm, meas_cov)[1]
    closed = mapper.start_new_map(carry)
    assert mapper.map_id == 1 and closed.map_id == 0
    # The stored map holds map points and their covariance (inverse-depth landmarks converted) with all the
    # cross-covariances: a filter rebuilt from it predicts the same measurements with the same joint S.
    rebuilt = StereoEkf.from_state(closed.R_map_cam, closed.p_map_cam, closed.landmarks_m, closed.P)
    z_re, Hp, Hm, _ = rebuilt.observe(CAM, in_front)
    S_re = rebuilt.joint_terms(in_front, Hp, Hm, meas_cov)[1]
    np.testing.assert_allclose(z_re, z_live, rtol=0, atol=1e-9)
    np.testing.assert_allclose(S_re, S_live, rtol=1e-8, atol=1e-10)
    # ... and the cross terms matter here: without the pose-landmark and landmark-landmark blocks S differs.
    block = np.concatenate([np.zeros(6, dtype=np.int64), 1 + np.repeat(np.arange(rebuilt.n_landmarks), 3)])
    rebuilt.P = np.where(block[:, None] == block[None, :], rebuilt.P, 0.0)  # pose and per-landmark blocks
    S_diag = rebuilt.joint_terms(in_front, Hp, Hm, meas_cov)[1]
    assert np.abs(S_diag - S_live).max() > 0.01 * np.abs(S_live).max()
    blocks = np.stack([closed.P[6 + 3 * i : 9 + 3 * i, 6 + 3 * i : 9 + 3 * i] for i in range(len(ids))])
    np.testing.assert_allclose(blocks, lm.cov_m2, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(mapper.T_map_cam, np.eye(4))
    np.testing.assert_allclose(mapper.pose_cov, np.zeros((6, 6)))
    np.testing.assert_array_equal(mapper.landmark_ids(), carry)
    np.testing.assert_allclose(
        mapper.landmark_positions(), (pos_before - T_map_cam[:3, 3]) @ T_map_cam[:3, :3], atol=1e-12
    )
    np.testing.assert_allclose(mapper.T_world_map, T_map_cam, atol=1e-12)
    for i in range(30, 45):
        out = mapper.process(i, i / sim.rate_hz, sim.frames[i].landmarks)
        assert out.map_id == 1 and out.n_matched >= 10
    # T_world_cam keeps tracking the ground truth across the change of local map.
    T_gt = se3_inverse(sim.poses[0]) @ sim.poses[44]
    assert np.linalg.norm(out.T_world_cam[:3, 3] - T_gt[:3, 3]) < 0.05
    # Switch back into map 0 with the relative transform of the two map frames.
    second = mapper.switch_to_map(closed, T_map_cam)
    assert mapper.map_id == 0 and second.map_id == 1
    expected = T_map_cam @ se3(second.R_map_cam, second.p_map_cam)
    np.testing.assert_allclose(mapper.T_map_cam, expected, atol=1e-9)
    out = mapper.process(45, 4.5, sim.frames[45].landmarks)
    assert out.map_id == 0 and out.n_matched >= 10
    assert np.linalg.norm(out.T_world_cam[:3, 3] - (se3_inverse(sim.poses[0]) @ sim.poses[45])[:3, 3]) < 0.05
    with pytest.raises(VisionSubmapsError):
        mapper.start_new_map(np.array([10**9]))


def test_non_increasing_timestamp_raises() -> None:
    sim = simulate(seed=6, n_frames=3)
    mapper = LocalMapper(CAM, SIM_CONFIG)
    mapper.process(0, 0.0, sim.frames[0].landmarks)
    with pytest.raises(VisionSubmapsError):
        mapper.process(1, 0.0, sim.frames[1].landmarks)


def test_non_finite_observations_are_ignored() -> None:
    sim = simulate(seed=8, n_frames=5)
    mapper = LocalMapper(CAM, SIM_CONFIG)
    for i in range(5):
        lm = sim.frames[i].landmarks
        center = lm.center_px.copy()
        center[0] = np.nan
        bad = StereoLandmarks(**{**{k: getattr(lm, k) for k in lm.__dataclass_fields__}, "center_px": center})
        out = mapper.process(i, i * 0.1, bad)
        assert np.all(np.isfinite(out.T_map_cam)) and np.all(np.isfinite(mapper.landmark_positions()))
    assert out.n_matched >= 10


@pytest.mark.slow
def test_euroc_v101_micro_static_drift(euroc_micro: Path) -> None:
    """Real EuRoC V1_01 snippet (platform standing still, 3.3 mm of ground-truth motion): drift < 2 cm.

    Runs the real front end (about a minute on two cores) on the rectified pairs, then the map stage.
    """
    from vision_submaps.datasets.sequence import open_sequence

    seq = open_sequence(euroc_micro)
    outputs = _front_end_and_map(seq)
    assert len(outputs) == len(seq) >= 90
    drift_m = max(float(np.linalg.norm(o.T_map_cam[:3, 3])) for o in outputs)
    rot_deg = max(np.rad2deg(np.linalg.norm(so3_log(o.T_map_cam[:3, :3]))) for o in outputs)
    assert drift_m < 0.02, f"drift {drift_m * 1e3:.1f} mm"
    assert rot_deg < 0.5
    assert not any(o.predicted_only or o.recovered for o in outputs)
    assert min(o.n_matched for o in outputs[1:]) >= 30


@pytest.mark.slow
def test_rendered_room_to_corridor_end_to_end() -> None:
    """Rendered office → corridor sequence (100 frames at 10 Hz, 7 m) through the real front end: ATE ≤ 1 %."""
    from vision_submaps.datasets.sequence import open_sequence
    from vision_submaps.synthetic.generate import cached_sequence

    seq = open_sequence(cached_sequence("office_corridor", "room_to_corridor", frames=100, stride=2))
    assert seq.groundtruth is not None
    outputs = _front_end_and_map(seq)
    T_gt = seq.groundtruth.T_world_cam
    assert len(T_gt) == len(outputs)
    T0_inv = se3_inverse(T_gt[0])
    err = np.array([o.T_map_cam[:3, 3] - (T0_inv @ T)[:3, 3] for o, T in zip(outputs, T_gt, strict=True)])
    ate = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    distance = float(np.sum(np.linalg.norm(np.diff(T_gt[:, :3, 3], axis=0), axis=1)))
    assert distance > 5.0
    assert ate <= 0.01 * distance, f"ATE {ate:.3f} m over {distance:.1f} m"
    assert not any(o.predicted_only for o in outputs[1:])


def test_initial_covariance_recheck_only_inflates_towards_the_independent_depth() -> None:
    """A new Cartesian landmark's pixel covariance is re-evaluated once, at the disparity of its first re-observation."""
    sim = simulate(seed=9, n_frames=1)
    mapper = LocalMapper(CAM, dataclasses.replace(SIM_CONFIG, inverse_depth=False))
    mapper.process(0, 0.0, sim.frames[0].landmarks)
    n = mapper.n_landmarks
    assert mapper._init_z is not None and mapper._pending is not None  # kept only with the re-check on
    assert LocalMapper(CAM, SIM_CONFIG)._pending is None  # inverse depth: no re-check, no creation pixels
    assert n >= 10 and np.all(mapper._pending)
    slots = np.arange(n)
    z0 = mapper._init_z.copy()
    cov0 = mapper.ekf.landmark_cov(slots)
    # Re-observed from the same pose: slots 0..n/2 with 20 % less disparity, the others with 20 % more.
    z_new = z0.copy()
    half = n // 2
    d = z0[:, 0] - z0[:, 2]
    z_new[:half, 2] = z0[:half, 0] - 0.8 * d[:half]
    z_new[half:, 2] = z0[half:, 0] - 1.2 * d[half:]
    mapper._recheck_initial_cov(slots, z_new)
    cov1 = mapper.ekf.landmark_cov(slots)
    assert not np.any(mapper._pending)
    np.testing.assert_allclose(cov1[half:], cov0[half:], rtol=0, atol=1e-15)  # larger disparity: unchanged
    sigma = SIM_CONFIG.pixel_sigma_px
    for k in range(half):
        # Depth variance along the creating camera's z axis grows to the value at the re-check disparity
        # (limited to d - 6σ), about (d / d')⁴ times the original.
        d_alt = max(0.8 * d[k], d[k] - 6 * sigma)
        ratio = cov1[k][2, 2] / cov0[k][2, 2]  # the map frame is the creating camera
        assert ratio == pytest.approx((d[k] / d_alt) ** 4, rel=0.05)
        assert np.linalg.eigvalsh(cov1[k] - cov0[k]).min() > -1e-15
    mapper._recheck_initial_cov(slots, z_new)  # once only
    np.testing.assert_allclose(mapper.ekf.landmark_cov(slots), cov1, rtol=0, atol=0)


def test_landmarks_are_created_by_parallax_whatever_the_resolution() -> None:
    # 30 points from 2 to 14 m ahead; the default parallax 0.015 rad maps those within b / 0.015 = 8 m at
    # full and at half resolution (6 px and 3 px of disparity).
    rng = np.random.default_rng(4)
    z_m = np.linspace(2.0, 14.0, 30)
    P = np.column_stack([rng.uniform(-0.3, 0.3, 30) * z_m, rng.uniform(-0.2, 0.2, 30) * z_m, z_m])
    half = StereoCamera(
        fx_px=200.0, fy_px=200.0, cx_px=159.5, cy_px=119.5, baseline_m=0.12, width_px=320, height_px=240
    )
    for cam in (CAM, half):
        z = observe(cam, np.eye(3), np.zeros(3), P)[0]
        lm = _stereo_landmarks(z, _rootsift(rng.gamma(0.5, size=(len(z), 128))), 0.3, rng, cam)
        mapper = LocalMapper(cam, SIM_CONFIG)
        mapper.process(0, 0.0, lm)
        depths = np.sort(mapper.landmark_positions()[:, 2])
        assert len(depths) == int(np.sum(z_m <= 8.0)), cam
        assert depths.max() <= 8.0 + 1e-6


def _front_end_and_map(seq: Any) -> list[Any]:
    """The real front end and the map stage over every pair of a sequence, as the pipeline feeds it (landmarks,
    the corner keypoints of pairs after one with few landmarks, the thumbnails): the mapper's output per frame."""
    from vision_submaps.frontend.stereo import StereoFrontend

    rig = seq.rectified_rig
    mapper = LocalMapper(StereoCamera.from_rig(rig))
    outputs = []
    with StereoFrontend(rig, expected_pairs=len(seq)) as frontend:
        for frame in seq:
            fe = frontend.process(frame.left, frame.right)
            outputs.append(
                mapper.process(frame.index, frame.timestamp_s, fe.landmarks, fe.keypoints, fe.thumbnail)
            )
    return outputs


def _stereo_keypoints(
    rng: np.random.Generator, T_world_cam: np.ndarray, points: np.ndarray, codes: np.ndarray, sigma_px: float
) -> StereoKeypoints:
    """The keypoints of a stereo pair at ``T_world_cam``: the visible points' stereo pixels with noise and their
    binary codes with 8 of 256 bits flipped, in a random order."""
    from vision_submaps.core.types import StereoKeypoints
    from vision_submaps.mapping.observation import project_stereo

    T = se3_inverse(T_world_cam)
    pc = points @ T[:3, :3].T + T[:3, 3]
    z, _ = project_stereo(CAM, np.where(pc[:, 2:3] > 0.2, pc, np.nan))
    ok = (
        (pc[:, 2] > 0.2)
        & (z[:, 0] > 0) & (z[:, 0] < CAM.width_px) & (z[:, 1] > 0) & (z[:, 1] < CAM.height_px)
        & (z[:, 0] - z[:, 2] > 1.0)
    )  # fmt: skip
    idx = rng.permutation(np.flatnonzero(ok))
    bits = np.unpackbits(codes[idx], axis=1)
    flip = np.argsort(rng.uniform(size=bits.shape), axis=1)[:, :8]
    np.put_along_axis(bits, flip, 1 - np.take_along_axis(bits, flip, axis=1), axis=1)
    return StereoKeypoints(z[idx] + rng.normal(0.0, sigma_px, (len(idx), 3)), np.packbits(bits, axis=1))


def test_keypoint_odometry_keeps_the_pose_where_region_landmarks_are_few() -> None:
    """Frames with 6 region landmarks each (too few for the region odometry) but about 940 corner keypoints (ORB
    keeps at most 1,000 an image): with the keypoints the odometry gives every prediction and the trajectory
    error stays below 1 % of the path (1.5 cm over 5.2 m; with 4,800 keypoints a frame it was 1.4 cm, and 11 cm
    if the keypoint odometry gave the prediction's mean only, as the region odometry does); without them the
    prediction is constant velocity on every frame."""
    from vision_submaps.mapping.odometry import OdometryConfig, estimate_relative_pose_keypoints

    sim = simulate(seed=21, n_frames=60)
    rng = np.random.default_rng(22)
    points = _surface_points(rng, density_per_m2=8.0)  # ~1,000 keypoints a frame, as ORB's n_features
    codes = rng.integers(0, 256, (len(points), 32), dtype=np.uint8)
    kps = [_stereo_keypoints(rng, T, points, codes, 0.5) for T in sim.poses]
    # The odometry alone, between two frames: the relative motion to a fraction of a millimetre and degree.
    res = estimate_relative_pose_keypoints(kps[10], kps[11], CAM, 0.1, OdometryConfig())
    truth = se3_inverse(sim.poses[10]) @ sim.poses[11]
    assert res.ok and res.n_inliers >= 100
    assert np.linalg.norm(res.T_prev_cur[:3, 3] - truth[:3, 3]) < 2e-3
    assert np.rad2deg(np.linalg.norm(so3_log(res.T_prev_cur[:3, :3].T @ truth[:3, :3]))) < 0.1
    few = StereoKeypoints(kps[11].z_px[:8], kps[11].descriptor[:8])
    assert not estimate_relative_pose_keypoints(kps[10], few, CAM, 0.1, OdometryConfig()).ok

    def run(with_keypoints: bool) -> tuple[list[MapFrame], float]:
        mapper = LocalMapper(CAM, SIM_CONFIG)
        outs, errs = [], []
        T0_inv = se3_inverse(sim.poses[0])
        for i, f in enumerate(sim.frames):
            lm = f.landmarks.subset(np.arange(min(6, len(f.landmarks))))
            out = mapper.process(i, i / sim.rate_hz, lm, kps[i] if with_keypoints else None)
            outs.append(out)
            errs.append(np.linalg.norm(out.T_map_cam[:3, 3] - (T0_inv @ sim.poses[i])[:3, 3]))
        return outs, float(np.sqrt(np.mean(np.square(errs))))

    with_kp, ate_kp = run(True)
    without, _ = run(False)
    assert all(o.vo_ok and o.vo_keypoints for o in with_kp[1:])
    assert not any(o.vo_ok for o in without[1:])
    distance = sum(
        np.linalg.norm(b[:3, 3] - a[:3, 3]) for a, b in zip(sim.poses, sim.poses[1:], strict=False)
    )
    assert ate_kp < 0.01 * distance, (ate_kp, distance)
