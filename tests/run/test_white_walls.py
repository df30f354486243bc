"""A rendered low-contrast world: white walls under soft light, two posters per area, no furniture.

The validation world ``sequences/worlds/validation/white_walls.yaml`` along its whole walk (769 frames,
23.5 m: around the ward, through a 10 m corridor, into the office). Its pairs keep a dozen region landmarks
each: without the contrast stretch and the corner keypoints the odometry failed on three frames in four
(docs/ekf.md). Slow (a few minutes: the render and the run): ``python -m pytest -m slow``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from vision_submaps.core.formats import read_csv
from vision_submaps.evaluation.evaluate import evaluate_results
from vision_submaps.run.pipeline import PipelineConfig
from vision_submaps.run.runner import run_sequence
from vision_submaps.synthetic.generate import render_sequence

WORLD = Path(__file__).resolve().parents[2] / "sequences" / "worlds" / "validation" / "white_walls.yaml"


@pytest.mark.slow
def test_white_walls_keep_the_odometry_the_trajectory_and_the_doors(tmp_path: Path) -> None:
    """Odometry ok on ≥ 95 % of the frames, ATE ≤ 1 % of the distance, both doors found within 1 m."""
    seq = render_sequence(WORLD, "ward_corridor_office", tmp_path / "seq")
    out = tmp_path / "run"
    run_sequence(seq, out, PipelineConfig(), plots=False)
    rows = read_csv(out / "frames.csv")
    assert sorted(int(r["n_stereo"]) for r in rows)[len(rows) // 2] < 60  # a sparse scene (median < 60)
    ok = sum(int(r["vo_ok"]) for r in rows[1:]) / (len(rows) - 1)
    assert ok >= 0.95, f"odometry ok on {ok:.0%} of the frames"
    rep = evaluate_results(out, seq)
    assert rep["trajectory"]["ate_percent_of_travel"] <= 1.0, rep["trajectory"]
    tr = rep["transitions"]
    assert tr["n_true"] == 2 and tr["f1"] == 1.0 and tr["false_splits"] == [], tr
