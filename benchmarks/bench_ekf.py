"""EKF update time against the number of landmarks (target: <= 5 ms per frame at 200 landmarks).

For each map size a filter is filled with landmarks seen from the origin, then a frame's batch update with
``--obs`` associated observations is timed: the joint terms (``P H^T`` and ``S``) and the update itself
(Cholesky, gain, covariance downdate). The time of the whole per-frame map stage on a simulated sequence
(``LocalMapper.process``, with odometry and association) is printed too when ``--mapper`` is given.

``--nees RUNS`` instead runs the consistency Monte Carlo of the whole map stage: ``RUNS`` simulated room runs of
60 frames (the simulation of ``tests/test_mapping.py``, seeds ``--seed0`` on) and their average pose NEES
against the two-sided 95 % χ²(6) bounds. ``--set FIELD=VALUE`` (repeatable) changes a ``MapperConfig`` field
for the ablations of docs/ekf.md, e.g. ``--set inverse_depth=False --set odometry_gates_only=False`` (the former
design) or ``--set cartesian_linearity_index=0``; ``--set odometry.FIELD=VALUE`` changes a field of its
``OdometryConfig``; ``--sim FIELD=VALUE`` changes an argument of the simulation (``sigma_px``, ``p_detect``,
``n_clutter``, ``repeated_share``). ``--long RUNS`` runs the 240-frame room → corridor path instead (seeds 7,
21, 22, ...) and prints the mean pose NEES of the last 60 frames, the ATE and the association counts.

``--filter-nees RUNS`` runs the filter-maths Monte Carlo of ``tests/test_ekf.py`` (true association, odometry
noise drawn from its covariance, σ = 0.8 px; seeds 100 on) and prints its pose ANEES; ``--filter-cartesian``
creates Cartesian landmarks instead of inverse-depth ones. ``--rendered`` runs the rendered
``office_corridor/room_to_corridor`` sequence (100 frames, stride 2) through the real front end and the map
stage with ``MapperConfig()`` (and the ``--set`` overrides) and prints the ATE (slow: renders on first use,
then about 30 s).

Usage:
    python benchmarks/bench_ekf.py [--obs 50] [--repeats 50] [--threads 1] [--mapper]
    python benchmarks/bench_ekf.py --nees 14 [--seed0 100] [--set FIELD=VALUE ...] [--sim FIELD=VALUE ...]
    python benchmarks/bench_ekf.py --long 6 [--set FIELD=VALUE ...]
    python benchmarks/bench_ekf.py --filter-nees 12 [--filter-cartesian]
    python benchmarks/bench_ekf.py --rendered [--set FIELD=VALUE ...]
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.types import StereoLandmarks
from vision_submaps.mapping.ekf import StereoEkf
from vision_submaps.mapping.observation import observe

CAM = StereoCamera(
    fx_px=400.0, fy_px=400.0, cx_px=319.5, cy_px=239.5, baseline_m=0.12, width_px=640, height_px=480
)


def _filled_filter(n_landmarks: int, rng: np.random.Generator) -> StereoEkf:
    ekf = StereoEkf(pose_cov=np.diag([1e-5] * 3 + [1e-4] * 3))
    pts = np.column_stack(
        [rng.uniform(-2, 2, n_landmarks), rng.uniform(-1.5, 1.5, n_landmarks), rng.uniform(2, 6, n_landmarks)]
    )
    ekf.augment(CAM, observe(CAM, np.eye(3), np.zeros(3), pts)[0], 0.25 * np.eye(3))
    ekf.predict(np.eye(3), np.array([0.0, 0.0, 0.05]), np.diag([1e-5] * 3 + [1e-4] * 3))
    return ekf


def bench_update(n_landmarks: int, n_obs: int, repeats: int, seed: int = 0) -> tuple[float, float]:
    """Median milliseconds of (joint terms, update) for one batch of ``n_obs`` observations."""
    rng = np.random.default_rng(seed)
    t_joint, t_update = [], []
    meas_cov = 0.25 * np.eye(3)
    for _ in range(repeats):
        ekf = _filled_filter(n_landmarks, rng)
        slots = np.sort(rng.choice(n_landmarks, size=min(n_obs, n_landmarks), replace=False))
        z_hat, Hp, Hm, _ = ekf.observe(CAM, slots)
        nu = rng.normal(0.0, 0.5, z_hat.shape)
        t0 = time.perf_counter()
        PHt, S = ekf.joint_terms(slots, Hp, Hm, meas_cov)
        t1 = time.perf_counter()
        ekf.update(slots, nu, PHt, S)
        t2 = time.perf_counter()
        t_joint.append(t1 - t0)
        t_update.append(t2 - t1)
    return 1e3 * float(np.median(t_joint)), 1e3 * float(np.median(t_update))


def bench_mapper(n_frames: int = 120, seed: int = 0) -> dict[str, float]:
    """Median per-step times of ``LocalMapper.process`` on random points around a forward-moving camera."""
    from vision_submaps.core.geometry import so3_exp
    from vision_submaps.mapping import LocalMapper, MapperConfig
    from vision_submaps.mapping.observation import triangulate_stereo

    rng = np.random.default_rng(seed)
    world = np.column_stack(
        [rng.uniform(-4, 4, 3000), rng.uniform(-1.5, 1.5, 3000), rng.uniform(0, 20, 3000)]
    )
    desc = rng.normal(size=(len(world), 128))
    desc /= np.linalg.norm(desc, axis=1, keepdims=True)
    mapper = LocalMapper(CAM, MapperConfig(pixel_sigma_px=0.5))
    times: dict[str, list[float]] = {}
    for i in range(n_frames):
        R = so3_exp([0.0, 0.1 * np.sin(0.05 * i), 0.0])
        p = np.array([0.0, 0.0, 0.05 * i])
        z, _, _, c = observe(CAM, R, p, world)
        vis = (
            (c[:, 2] > 0.5)
            & (c[:, 2] < 8)
            & (z[:, 0] > 2)
            & (z[:, 0] < 637)
            & (z[:, 1] > 2)
            & (z[:, 1] < 477)
        )
        idx = np.flatnonzero(vis & (rng.uniform(size=len(world)) < 0.6))
        zz = z[idx] + rng.normal(0, 0.5, (len(idx), 3))
        d = desc[idx] + rng.normal(0, 0.025, (len(idx), 128))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        X, J = triangulate_stereo(CAM, zz)
        n = len(idx)
        lm = StereoLandmarks(
            center_px=zz[:, :2],
            shape_px2=np.tile(np.eye(2) * 25.0, (n, 1, 1)),
            major_px=np.full(n, 5.0),
            minor_px=np.full(n, 5.0),
            angle_deg=np.zeros(n),
            disparity_px=zz[:, 0] - zz[:, 2],
            right_center_px=zz[:, [2, 1]],
            point_cam_m=X,
            point_cov_m2=0.25 * J @ J.transpose(0, 2, 1),
            descriptor=d.astype(np.float32),
            quality=np.ones(n),
        )
        out = mapper.process(i, 0.1 * i, lm)
        if i >= 10:  # skip the start-up, when the map is still filling
            for name in ("odometry_ms", "predict_ms", "associate_ms", "update_ms", "manage_ms", "total_ms"):
                times.setdefault(name, []).append(getattr(out.times, name))
            times.setdefault("n_landmarks", []).append(out.n_landmarks)
            times.setdefault("n_matched", []).append(out.n_matched)
    return {k: float(np.median(v)) for k, v in times.items()}


def _parse(overrides: list[str]) -> dict[str, Any]:
    """``FIELD=VALUE`` items as a dict (values parsed as Python literals)."""
    changes = {}
    for item in overrides:
        name, _, value = item.partition("=")
        changes[name] = ast.literal_eval(value)
    return changes


def _config(overrides: list[str], base: Any = None) -> Any:
    """``base`` (default: the simulation's ``MapperConfig``) with ``FIELD=VALUE`` / ``odometry.FIELD=VALUE``
    overrides."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the simulation lives in the tests
    from tests.mapping.test_mapping import SIM_CONFIG

    config = SIM_CONFIG if base is None else base
    changes = _parse(overrides)
    odometry = {k.partition(".")[2]: v for k, v in changes.items() if k.startswith("odometry.")}
    changes = {k: v for k, v in changes.items() if not k.startswith("odometry.")}
    if odometry:
        changes["odometry"] = dataclasses.replace(config.odometry, **odometry)
    return dataclasses.replace(config, **changes)


def bench_nees(runs: int, seed0: int, overrides: list[str], sim_overrides: list[str]) -> None:
    """Print the per-run and average pose NEES of the map stage on the simulated room (60 frames per run)."""
    from scipy.stats import chi2

    config = _config(overrides)
    sim_args = _parse(sim_overrides)
    from tests.mapping.test_mapping import run_mapper, simulate

    per_run, ate = [], []
    for r in range(runs):
        stats = run_mapper(simulate(seed=seed0 + r, n_frames=60, **sim_args), config)
        per_run.append(float(np.mean(stats.nees)))
        ate.append(stats.ate_rmse_m)
    lo, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    label = " ".join(overrides + [f"sim:{item}" for item in sim_overrides]) or "defaults"
    print(f"pose NEES per run ({label}): " + " ".join(f"{v:.1f}" for v in per_run))
    print(
        f"ANEES {np.mean(per_run):.2f} over {runs} runs x 60 frames (seeds {seed0}-{seed0 + runs - 1}), "
        f"95 % bounds [{lo:.2f}, {hi:.2f}]; mean ATE {100 * np.mean(ate):.2f} cm"
    )


def bench_long(runs: int, overrides: list[str]) -> None:
    """Print pose NEES of the last 60 frames, ATE and association precision of 240-frame room → corridor runs."""
    config = _config(overrides)
    from tests.mapping.test_mapping import run_mapper, simulate

    seeds = [7] + list(range(21, 20 + runs))  # 7 is the run of tests/test_mapping.py
    last, ate, prec = [], [], []
    counts = []
    for seed in seeds:
        stats = run_mapper(simulate(seed=seed), config)
        last.append(float(np.mean(stats.nees[-60:])))
        ate.append(stats.ate_rmse_m)
        prec.append(stats.precision)
        later = stats.outputs[1:]  # the first frame creates the map
        counts.append(
            (
                stats.n_assoc,
                min(o.n_matched for o in later),
                sum(not o.vo_ok for o in later),
                len(later),
                sum(o.predicted_only for o in later),
                sum(o.recovered for o in later),
            )
        )
    print(f"240-frame runs ({' '.join(overrides) or 'defaults'}), seeds {seeds}:")
    print(
        "  pose NEES of the last 60 frames: "
        + " ".join(f"{v:.1f}" for v in last)
        + f"  (mean {np.mean(last):.1f})"
    )
    print("  ATE cm: " + " ".join(f"{100 * v:.2f}" for v in ate) + f"; lowest precision {min(prec):.4f}")
    for seed, (n_assoc, fewest, vo_failed, n, no_update, reloc) in zip(seeds, counts, strict=True):
        print(
            f"  seed {seed}: {n_assoc} associations, fewest in a frame {fewest}, odometry failures "
            f"{vo_failed} of {n}, frames without update {no_update}, relocalised {reloc}"
        )


def bench_filter_nees(runs: int, cartesian: bool) -> None:
    """Print the pose ANEES of the filter-maths Monte Carlo of ``tests/test_ekf.py`` (60 frames per run)."""
    from scipy.stats import chi2

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.mapping.test_ekf import _simulate_filter_run

    per_run = [
        float(np.mean(_simulate_filter_run(100 + r, 60, check_every_step=False, inverse_depth=not cartesian)))
        for r in range(runs)
    ]
    lo, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    kind = "Cartesian" if cartesian else "inverse-depth"
    print(
        f"filter maths, {kind} landmarks: ANEES {np.mean(per_run):.2f} over {runs} runs x 60 frames "
        f"(seeds 100-{99 + runs}), 95 % bounds [{lo:.2f}, {hi:.2f}]"
    )


def bench_rendered(overrides: list[str]) -> None:
    """Print the ATE of the map stage on the rendered room → corridor sequence through the real front end."""
    from vision_submaps.core.geometry import se3_inverse
    from vision_submaps.datasets.sequence import open_sequence
    from vision_submaps.frontend.stereo import StereoFrontend
    from vision_submaps.mapping import LocalMapper, MapperConfig
    from vision_submaps.synthetic.generate import cached_sequence

    config = _config(overrides, base=MapperConfig())
    seq = open_sequence(cached_sequence("office_corridor", "room_to_corridor", frames=100, stride=2))
    if seq.groundtruth is None:
        raise SystemExit("the rendered sequence has no ground truth")
    rig = seq.rectified_rig
    mapper = LocalMapper(StereoCamera.from_rig(rig), config)
    outputs, n_detected = [], []
    with StereoFrontend(rig) as frontend:
        for frame in seq:
            landmarks = frontend.process(frame.left, frame.right).landmarks
            n_detected.append(len(landmarks))
            outputs.append(mapper.process(frame.index, frame.timestamp_s, landmarks))
    T_gt = seq.groundtruth.T_world_cam
    T0_inv = se3_inverse(T_gt[0])
    err = np.array([o.T_map_cam[:3, 3] - (T0_inv @ T)[:3, 3] for o, T in zip(outputs, T_gt, strict=True)])
    ate = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    distance = float(np.sum(np.linalg.norm(np.diff(T_gt[:, :3, 3], axis=0), axis=1)))
    print(
        f"rendered office_corridor/room_to_corridor ({' '.join(overrides) or 'defaults'}): {len(outputs)} frames, "
        f"{distance:.2f} m, ATE {100 * ate:.2f} cm ({100 * ate / distance:.2f} % of the path); fewest "
        f"landmarks in a frame {min(n_detected)}, fewest associations {min(o.n_matched for o in outputs[1:])}, "
        f"odometry failures {sum(not o.vo_ok for o in outputs[1:])}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--obs", type=int, default=50, help="associated observations per update")
    parser.add_argument("--repeats", type=int, default=50, help="timed updates per map size")
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads")
    parser.add_argument("--mapper", action="store_true", help="also time the whole map stage per frame")
    parser.add_argument("--nees", type=int, default=0, help="run the NEES Monte Carlo with this many runs")
    parser.add_argument("--seed0", type=int, default=100, help="first simulation seed of --nees")
    parser.add_argument("--long", type=int, default=0, help="run this many 240-frame room -> corridor runs")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="MapperConfig override, odometry.FIELD for its OdometryConfig (--nees/--long/--rendered)",
    )
    parser.add_argument(
        "--sim", action="append", default=[], metavar="FIELD=VALUE", help="simulation argument (--nees)"
    )
    parser.add_argument("--filter-nees", type=int, default=0, help="filter-maths NEES Monte Carlo runs")
    parser.add_argument(
        "--filter-cartesian", action="store_true", help="--filter-nees with Cartesian landmarks"
    )
    parser.add_argument("--rendered", action="store_true", help="the rendered sequence through the front end")
    args = parser.parse_args()
    if args.nees > 0 or args.long > 0 or args.filter_nees > 0 or args.rendered:
        with threadpool_limits(args.threads):
            if args.nees > 0:
                bench_nees(args.nees, args.seed0, args.set, args.sim)
            if args.long > 0:
                bench_long(args.long, args.set)
            if args.filter_nees > 0:
                bench_filter_nees(args.filter_nees, args.filter_cartesian)
            if args.rendered:
                bench_rendered(args.set)
        return
    with threadpool_limits(args.threads):
        print(
            f"EKF batch update, {args.obs} stereo observations ({3 * args.obs} rows), {args.threads} BLAS thread(s)"
        )
        print(f"{'landmarks':>9} {'state':>6} {'joint ms':>9} {'update ms':>10} {'total ms':>9}")
        for n in (50, 100, 200, 400):
            tj, tu = bench_update(n, args.obs, args.repeats)
            print(f"{n:>9d} {6 + 3 * n:>6d} {tj:>9.2f} {tu:>10.2f} {tj + tu:>9.2f}")
        if args.mapper:
            stats = bench_mapper()
            print("LocalMapper.process medians: " + ", ".join(f"{k} {v:.1f}" for k, v in stats.items()))


if __name__ == "__main__":
    main()
