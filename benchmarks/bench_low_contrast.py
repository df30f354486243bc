"""The whole pipeline on EuRoC V1_01 micro as recorded and at reduced contrast plus noise.

Each degraded copy has ``I' = 128 + (I - 128) / FACTOR + N(0, SIGMA²)`` on every image
(:func:`vision_submaps.datasets.degrade.low_contrast_copy`, one noise draw per ``--seeds`` value). Per run it
prints the median stereo landmarks per frame, the median landmarks matched into the map, both as a percentage
of the original recording's, the camera drift (the platform stands still: any motion is error), the area
changes, and the front end's median time per pair and stretch gain.

Usage::

    python benchmarks/bench_low_contrast.py [--data DIR] [--factor 4] [--sigma 1.5] [--seeds 0,1]
        [--set frontend.contrast.enabled=false ...]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.core.formats import read_csv, read_tum
from vision_submaps.datasets.degrade import low_contrast_copy
from vision_submaps.run.pipeline import PipelineConfig, RunConfig
from vision_submaps.run.runner import run_sequence

DEFAULT_DATA = Path(
    os.environ.get("VISION_SUBMAPS_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)


def measure(sequence: Path, out: Path, cfg: PipelineConfig) -> dict[str, float]:
    """Run the pipeline and reduce ``frames.csv`` and the trajectory to the table's figures."""
    summary = run_sequence(sequence, out, cfg, plots=False)
    rows = read_csv(out / "frames.csv")
    _, T = read_tum(out / "trajectory.tum")
    return {
        "stereo": statistics.median(float(r["n_stereo"]) for r in rows),
        "matched": statistics.median(float(r["n_matched"]) for r in rows[1:]),
        "drift_mm": 1e3 * float(np.max(np.linalg.norm(T[:, :3, 3] - T[0, :3, 3], axis=1))),
        "splits": float(summary.n_area_changes),
        "frontend_ms": statistics.median(float(r["t_frontend_ms"]) for r in rows),
        "vo_ok": float(np.mean([r["vo_ok"] == "1" for r in rows[1:]])),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--factor", type=float, default=4.0)
    ap.add_argument("--sigma", type=float, default=1.5)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    source = args.data / "sequences" / "euroc_v101_micro"
    if not source.is_dir():
        print(f"EuRoC V1_01 micro not found at {source} (set --data or VISION_SUBMAPS_DATA)", file=sys.stderr)
        return 2
    cfg = from_dict(PipelineConfig, apply_overrides({"run": {"checkpoint_every": 0}}, args.set))
    assert isinstance(cfg.run, RunConfig)
    rows: list[tuple[str, dict[str, float]]] = []
    with tempfile.TemporaryDirectory() as tmp:
        base = measure(source, Path(tmp) / "orig", cfg)
        rows.append(("as recorded", base))
        for seed in (int(s) for s in args.seeds.split(",") if s):
            copy = low_contrast_copy(source, Path(tmp) / f"low{seed}", args.factor, args.sigma, seed)
            rows.append(
                (
                    f"1/{args.factor:g} contrast + σ {args.sigma:g}, draw {seed}",
                    measure(copy, Path(tmp) / f"run{seed}", cfg),
                )
            )
    print(f"overrides: {' '.join(args.set) or '(defaults)'}")
    print(
        "| frames | stereo landmarks (median) | % | matched (median) | % | drift (mm) | splits | VO ok | front end (ms, median) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name, r in rows:
        print(
            f"| {name} | {r['stereo']:.0f} | {100 * r['stereo'] / base['stereo']:.0f} | {r['matched']:.0f} | "
            f"{100 * r['matched'] / base['matched']:.0f} | {r['drift_mm']:.1f} | {r['splits']:.0f} | "
            f"{100 * r['vo_ok']:.0f} % | {r['frontend_ms']:.1f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
