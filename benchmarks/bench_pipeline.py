"""End-to-end throughput of ``run``: frames per second and time per stage on a synthetic world (640x480).

    python benchmarks/bench_pipeline.py [--world office_corridor] [--trajectory room_to_corridor] [--frames 300]
    python benchmarks/bench_pipeline.py --sequence PATH      # any supported sequence (e.g. EuRoC)
    python benchmarks/bench_pipeline.py --set run.prefetch_right=false   # a PipelineConfig override (repeatable)

Prints the median and mean ms per frame of each stage (front end, map, area detection), the frames/s of
the whole run (including image reading and rectification) and the load average before and after the run
(wall times on a shared machine are only comparable at the same load; the CPU time per frame is steadier).
The free-space stage is timed on its own afterwards over the run's first 60 frames and poses: the range scan
(part of the front end's time, on every ``every_frames``-th frame) and the grid update (part of the area
detection's time, every frame).
"""

from __future__ import annotations

import argparse
import os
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--world", default="office_corridor")
    ap.add_argument("--trajectory", default="room_to_corridor")
    ap.add_argument("--sequence", type=Path, default=None)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="PipelineConfig override"
    )
    args = ap.parse_args()
    cfg = load_config(PipelineConfig, None, args.set)
    if args.sequence is None:
        from vision_submaps.synthetic.generate import cached_sequence

        seq = cached_sequence(args.world, args.trajectory)
    else:
        seq = args.sequence
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu_s()
        summary = run_sequence(seq, Path(tmp) / "run", cfg, max_frames=args.frames, plots=False)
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
