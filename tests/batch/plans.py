"""Short plans for the batch tests and the comparison of two task folders."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from vision_submaps.core.formats import read_csv
from vision_submaps.run.results import FRAME_COLUMNS

SMALL_CAMERA = {"width": 320, "height": 240, "focal_px": 200.0}
#: Two short rendered sequences (6 and 10 frames at 320x240; the camera changes area in each).
SEQUENCES: list[Any] = [
    {"world": "ring", "trajectory": "loop", "frames": 6, "stride": 40, "camera": SMALL_CAMERA},
    {"world": "two_rooms", "trajectory": "through", "frames": 10, "stride": 20, "camera": SMALL_CAMERA},
]
#: Both images in the run's own process, as the example plans run them: a run of a few frames then starts
#: no second interpreter for the right image (≈ 2 s a run); the results are the same. No plots (≈ 1.2 s of a
#: run of a few frames; they are drawn by the same code as in ``run``, tested in tests/run).
FAST = ["frontend.experimental.parallel_detect=false", "run.plots=false"]
#: What may differ between two runs of the same task: the timings.
TIMING_KEYS = {"fps", "wall_time_s"}


def write_plan(folder: Path, sequences: list[Any], detectors: list[str]) -> Path:
    """``folder/plan.yaml``: the sequences with the detectors, each run with :data:`FAST`."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "plan.yaml"
    path.write_text(yaml.safe_dump({"sequences": sequences, "detectors": detectors, "set": FAST}))
    return path


def same_outputs(a: Path, b: Path) -> None:
    """Every file of two task folders byte-identical, but the timings (frames.csv ``t_*`` columns, run.json
    ``fps`` and ``wall_time_s``) and the results folder ``evaluation.json`` names."""
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    assert {"frames.csv", "run.json", "evaluation.json", "trajectory.tum"} <= {str(f) for f in files_a}
    for rel in files_a:
        if rel.name == "frames.csv":
            keys = [c for c in FRAME_COLUMNS if not c.startswith("t_")]
            rows_a, rows_b = read_csv(a / rel), read_csv(b / rel)
            assert [[r[k] for k in keys] for r in rows_a] == [[r[k] for k in keys] for r in rows_b]
        elif rel.name in ("run.json", "evaluation.json"):
            drop = TIMING_KEYS | ({"results"} if rel.name == "evaluation.json" else set())
            ja, jb = json.loads((a / rel).read_text()), json.loads((b / rel).read_text())
            assert {k: v for k, v in ja.items() if k not in drop} == {
                k: v for k, v in jb.items() if k not in drop
            }, rel
        else:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
