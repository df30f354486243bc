"""Batch throughput: 8 tasks one after the other in this process, then on a local cluster of 2 workers.

    python benchmarks/bench_batch.py [--frames 60] [--stride 4] [--workers 2] [--set KEY=VALUE ...]

The tasks are the four area detectors on two rendered sequences (office_corridor/room_to_corridor and
two_rooms/through, ``--frames`` frames every ``--stride``-th at 640x480; rendered into the world cache
first, not timed). The serial loop runs them with ``run``'s defaults in this process
(:func:`vision_submaps.batch.tasks.run_task` on each, as ``batch --workers 1`` or a shell loop of ``run`` +
``evaluate`` would); the batch runs them on ``--workers`` single-threaded worker processes (the cluster's
start and stop included) with the ``--set`` overrides, by default those of the example plans: the front end
on one core (``frontend.experimental.parallel_detect=false``; by default it works on the right image in a
child process of its own, a second core that a worker process does not have). Prints the wall time of each,
their ratio, the CPU count and the 1-minute load average before and after each (wall times on a shared
machine are only comparable at the same load), and checks that both give the same table (timings and
configuration ids aside). The four detectors of a sequence share one front end, so the batch computes it
once per sequence (``DIR/.frontend``, :mod:`vision_submaps.batch.batch`) where the serial loop, like a shell
loop of ``run``, computes it for every task; ``--also-unshared`` also times the batch with every task computing
its own (``batch --no-shared-frontend``).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from vision_submaps.batch.batch import run_batch
from vision_submaps.batch.engine import Engine
from vision_submaps.batch.plan import Plan, PlanConfig, SequenceSource, Task, config_id
from vision_submaps.batch.tasks import TaskResult
from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.run.pipeline import PipelineConfig

DETECTORS = ("default", "paper", "fixed_size", "frame_spectral")
CASES = (("office_corridor", "room_to_corridor"), ("two_rooms", "through"))
#: The overrides of the batch's tasks unless --set is given (as in examples/*.yaml).
BATCH_SET = ["frontend.experimental.parallel_detect=false"]


def tasks(frames: int, stride: int, extra: list[str]) -> list[Task]:
    """The 8 tasks: every detector on both sequences (rendered into the cache when not there)."""
    configs = []
    for d in DETECTORS:
        overrides = (f"areas.detector={d}", *extra)
        cfg = from_dict(PipelineConfig, apply_overrides({}, list(overrides)))
        configs.append(PlanConfig(f"{d}-{config_id(cfg)}", d, overrides))
    sources = [
        SequenceSource(f"{w}-{t}", "world", w, t, {"frames": frames, "stride": stride}) for w, t in CASES
    ]
    return Plan(tuple(sources), tuple(configs)).tasks()


def timed(
    work: list[Task], out: Path, workers: int, share_frontend: bool
) -> tuple[float, list[dict[str, object]]]:
    """Wall time of the batch on an engine of ``workers`` (started and stopped inside), and its table."""
    load = os.getloadavg()[0]
    started = time.perf_counter()
    with Engine[Task, TaskResult](workers, dashboard=False) as engine:
        result = run_batch(work, out, engine, share_frontend=share_frontend)
    seconds = time.perf_counter() - started
    print(
        f"{engine.note}{', the front end shared' if share_frontend else ''}: {seconds:.1f} s "
        f"(load average {load:.2f} before, {os.getloadavg()[0]:.2f} after)",
        flush=True,
    )
    if result.failed:
        raise SystemExit(f"tasks failed: {[r.error for r in result.failed]}")
    return seconds, result.rows


def _scores(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    """The table without its timings, configurations named by their detector."""
    return [
        {
            **{k: v for k, v in r.items() if k not in ("fps", "run_seconds")},
            "config": str(r["config"]).split("-")[0],
        }
        for r in rows
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60, help="frames of each sequence")
    ap.add_argument("--stride", type=int, default=4, help="keep every stride-th frame of the trajectory")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the batch")
    ap.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help=f"override of the batch's tasks (default {BATCH_SET})",
    )
    ap.add_argument(
        "--also-unshared",
        action="store_true",
        help="also time the batch with every task computing its own front end (--no-shared-frontend)",
    )
    args = ap.parse_args()
    batch_set = BATCH_SET if args.set is None else args.set
    serial_work, batch_work = tasks(args.frames, args.stride, []), tasks(args.frames, args.stride, batch_set)
    print(f"{len(serial_work)} tasks of {args.frames} frames, {os.cpu_count()} CPUs", flush=True)
    print(f"serial: run's defaults; batch: {' '.join(batch_set) or 'the same'}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        serial, rows_serial = timed(serial_work, Path(tmp) / "serial", 1, share_frontend=False)
        batch, rows_batch = timed(batch_work, Path(tmp) / "batch", args.workers, share_frontend=True)
        same = _scores(rows_serial) == _scores(rows_batch)
        print(
            f"serial {serial:.1f} s, batch on {args.workers} workers {batch:.1f} s, ratio {batch / serial:.2f}"
        )
        if args.also_unshared:
            alone, rows_alone = timed(batch_work, Path(tmp) / "alone", args.workers, share_frontend=False)
            same &= _scores(rows_serial) == _scores(rows_alone)
            print(f"batch without the shared front end {alone:.1f} s, ratio {alone / serial:.2f}")
    print(f"the same table (timings aside): {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
