"""End-to-end throughput of ``run``: frames per second and time per stage on a synthetic world (640x480).

    python benchmarks/bench_pipeline.py [--world office_corridor] [--trajectory room_to_corridor] [--frames 300]
    python benchmarks/bench_pipeline.py --sequence PATH      # any supported sequence (e.g. EuRoC)
    python benchmarks/bench_pipeline.py --set run.prefetch_right=false   # a PipelineConfig override (repeatable)

Prints the median and mean ms per frame of each stage (front end, map, area detection), the frames/s of
the whole run (including image reading and rectification, the start and the outputs), the steady rate after
the first tenth of the frames, the time until the first frame was done, and the load average before and
after the run (wall times on a shared machine are only comparable at the same load; the CPU time per frame
is steadier).
``--profile`` runs the pipeline instead in one thread (the right image detected in line: no worker process or
second thread, no read-ahead) under :mod:`cProfile` and prints the CPU ms per frame of each sub-step (region
detection of both images, descriptors, corner keypoints, contrast normalisation, stereo matching, range scan, odometry, EKF, covisibility graph,
eigen-solve, evidence, free-space grid, image reading, the rest; the run's start-up apart, in seconds): each
function's own time goes to the sub-step of its module, and time in library code (OpenCV, NumPy, SciPy) to
the sub-step of the project function that called it. In one thread the work is the serial CPU work per
frame, without the overlap of the default run. Reading and rectifying the next pair still runs in the
reader's thread, which the profiler does not see ("image reading" is what the main thread waits for).

The free-space stage is timed on its own afterwards over the run's first 60 frames and poses: the range scan
(part of the front end's time, on every ``every_frames``-th frame) and the grid update (part of the area
detection's time, every frame).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from vision_submaps.areas.freespace import FreeSpace
from vision_submaps.core.config import load_config
from vision_submaps.core.formats import read_csv, read_tum
from vision_submaps.datasets.sequence import open_sequence
from vision_submaps.frontend.rangescan import RangeScanner
from vision_submaps.run.pipeline import PipelineConfig
from vision_submaps.run.runner import run_sequence


def _time_free_space(seq: Path, poses: np.ndarray) -> tuple[float, float]:
    """Median ms of :meth:`RangeScanner.scan` per scanned pair and of :meth:`FreeSpace.update` per frame."""
    sequence = open_sequence(seq)
    defaults = PipelineConfig()
    cfg = defaults.frontend.rangescan
    fs = FreeSpace(defaults.areas.freespace)
    scanner = RangeScanner(sequence.rectified_rig, cfg)
    scan_ms, grid_ms = [], []
    for frame in sequence:
        if frame.index >= len(poses):
            break
        scan = None
        if frame.index % cfg.every_frames == 0:
            t0 = time.perf_counter()
            scan = scanner.scan(frame.left, frame.right)
            scan_ms.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        fs.update(scan, poses[frame.index], poses[0][:3, 1])
        grid_ms.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(scan_ms)), float(np.median(grid_ms))


def _children_cpu_s() -> float:
    """User + system CPU time of the ended child processes, seconds."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


#: Sub-steps of a frame by module (the first prefix that matches a function's file), in the order printed.
SUBSTEPS = (
    ("region detection", ("vision_submaps/frontend/regions.py", "vision_submaps/frontend/worker.py")),
    ("descriptors", ("vision_submaps/frontend/descriptors.py",)),
    ("range scan", ("vision_submaps/frontend/rangescan.py",)),
    ("corner keypoints", ("vision_submaps/frontend/keypoints.py",)),
    ("contrast, thumbnail", ("vision_submaps/frontend/photometric.py",)),
    ("stereo matching", ("vision_submaps/frontend/",)),
    ("odometry", ("vision_submaps/mapping/odometry.py",)),
    ("EKF", ("vision_submaps/mapping/",)),
    ("covisibility graph", ("vision_submaps/areas/covisibility.py",)),
    ("eigen-solve", ("vision_submaps/areas/spectral.py",)),
    ("free-space grid", ("vision_submaps/areas/freespace.py",)),
    ("evidence", ("vision_submaps/areas/",)),
    ("image reading", ("vision_submaps/datasets/", "vision_submaps/camera/")),
    ("run loop, outputs", ("vision_submaps/",)),
)


#: Work done once per run, not per frame (printed apart): imports, the rectification check of the first
#: pair, building the descriptor's modules.
START_UP = "start-up (once per run)"
_START_UP_FUNCTIONS = (
    ("vision_submaps/frontend/rectification.py", "check_rectified"),
    ("vision_submaps/frontend/descriptors.py", "__init__"),
)


def _substep(filename: str, function: str = "") -> str | None:
    path = filename.replace("\\", "/")
    if "importlib" in path or any(f in path and function == n for f, n in _START_UP_FUNCTIONS):
        return START_UP
    for name, prefixes in SUBSTEPS:
        if any(p in path for p in prefixes):
            return name
    return None


def _profile_table(stats: pstats.Stats, n_frames: int) -> list[tuple[str, float]]:
    """CPU ms per frame of each sub-step: own time by module, library time charged to the calling project
    function's sub-step (split over its callers in proportion to the time each call took)."""
    raw = stats.stats  # type: ignore[attr-defined]
    memo: dict[tuple[str, int, str], dict[str, float]] = {}

    def owners(func: tuple[str, int, str], depth: int = 0) -> dict[str, float]:
        """The fractions of ``func``'s time that belong to each sub-step."""
        step = _substep(func[0], func[2])
        if step is not None:
            return {step: 1.0}
        if func in memo:
            return memo[func]
        callers = raw[func][4] if func in raw else {}
        total = sum(v[3] for v in callers.values())
        out: dict[str, float] = {}
        if depth < 40 and total > 0.0:
            memo[func] = {}  # a recursive cycle counts as unowned
            for caller, v in callers.items():
                for k, f in owners(caller, depth + 1).items():
                    out[k] = out.get(k, 0.0) + f * v[3] / total
        memo[func] = out or {"other (threads, interpreter)": 1.0}
        return memo[func]

    ms: dict[str, float] = {}
    for func, (_, _, tt, _, _) in raw.items():
        for k, f in owners(func).items():
            ms[k] = ms.get(k, 0.0) + 1e3 * tt * f / n_frames
    order = [name for name, _ in SUBSTEPS] + ["other (threads, interpreter)", START_UP]
    return [(k, ms.get(k, 0.0)) for k in order if k in ms]


def profile(seq: Path, cfg: PipelineConfig, frames: int) -> None:
    """``--profile``: the CPU ms per frame of every sub-step of a single-threaded run."""
    from dataclasses import replace

    cfg = replace(cfg, run=replace(cfg.run, prefetch_right=False, checkpoint_every=0))
    load0 = os.getloadavg()[0]
    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        prof.enable()
        summary = run_sequence(seq, Path(tmp) / "run", cfg, max_frames=frames, plots=False)
        prof.disable()
        wall = time.perf_counter() - t0
    n = summary.n_frames
    table = _profile_table(pstats.Stats(prof), n)
    once = sum(v for k, v in table if k == START_UP) * n / 1e3  # seconds
    table = [(k, v) for k, v in table if k != START_UP]
    total = sum(v for _, v in table)
    print(f"{seq}: {n} frames in one thread, {1e3 * wall / n:.0f} ms/frame wall under the profiler")
    print(f"{'sub-step':<30}{'CPU ms/frame':>14}{'share':>8}")
    for name, v in table:
        print(f"{name:<30}{v:>14.1f}{100 * v / total:>7.0f}%")
    print(f"{'total':<30}{total:>14.1f}")
    print(
        f"{START_UP}: {once:.1f} s (imports, the first pair's rectification check, the descriptor's modules)"
    )
    print(
        f"load average (1 min) before / after: {load0:.1f} / {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--world", default="office_corridor")
    ap.add_argument("--trajectory", default="room_to_corridor")
    ap.add_argument("--sequence", type=Path, default=None)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="PipelineConfig override"
    )
    ap.add_argument("--profile", action="store_true", help="CPU ms per sub-step of a single-threaded run")
    args = ap.parse_args()
    cfg = load_config(
        PipelineConfig,
        None,
        ["frontend.experimental.parallel_detect=false", *args.set] if args.profile else args.set,
    )
    if args.sequence is None:
        from vision_submaps.synthetic.generate import cached_sequence

        seq = cached_sequence(args.world, args.trajectory)
    else:
        seq = args.sequence
    if args.profile:
        profile(Path(seq), cfg, args.frames)
        return
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        done_at: list[float] = []  # when each frame was done (perf_counter)
        t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu_s()
        summary = run_sequence(
            seq,
            Path(tmp) / "run",
            cfg,
            max_frames=args.frames,
            plots=False,
            progress=lambda *_: done_at.append(time.perf_counter()),
        )
        # The front end's worker process has ended with the run: its CPU time is among the children's.
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0 + _children_cpu_s() - k0
        rows = read_csv(Path(tmp) / "run" / "frames.csv")
        _, poses = read_tum(Path(tmp) / "run" / "trajectory.tum")
    n = summary.n_frames
    print(
        f"{seq}: {n} frames, {n / wall:.1f} frames/s wall ({1e3 * wall / n:.0f} ms/frame), "
        f"{1e3 * cpu / n:.0f} ms CPU/frame"
    )
    if len(done_at) > 10:
        # Without the run's start (imports, the worker's start, the rectification check) and end (outputs).
        k = len(done_at) // 10
        steady = (len(done_at) - 1 - k) / (done_at[-1] - done_at[k])
        print(
            f"steady state (frames {k + 1}-{len(done_at)}): {steady:.1f} frames/s "
            f"({1e3 / steady:.0f} ms/frame); first frame done {done_at[0] - t0:.1f} s after the start"
        )
    print(f"{'stage':<14}{'median ms':>10}{'mean ms':>10}{'p95 ms':>10}")
    for col in ("t_frontend_ms", "t_map_ms", "t_areas_ms", "t_total_ms"):
        v = np.array([float(r[col]) for r in rows])
        print(f"{col[2:-3]:<14}{np.median(v):>10.1f}{np.mean(v):>10.1f}{np.percentile(v, 95):>10.1f}")
    scan_ms, grid_ms = _time_free_space(seq, poses[:60])
    print(f"free space: range scan {scan_ms:.2f} ms per scanned pair, grid update {grid_ms:.2f} ms per frame")
    landmarks = np.array([float(r["n_stereo"]) for r in rows])
    print(f"stereo landmarks per frame: median {np.median(landmarks):.0f}")
    print(
        f"load average (1 min) before / after: {load0:.1f} / {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)"
    )


if __name__ == "__main__":
    main()
