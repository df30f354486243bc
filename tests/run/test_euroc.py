"""The whole pipeline on real frames: EuRoC V1_01 micro as recorded and at a quarter of its contrast."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vision_submaps.core.formats import read_csv, read_tum
from vision_submaps.run.pipeline import PipelineConfig, RunConfig
from vision_submaps.run.runner import run_sequence


@pytest.fixture(scope="module")
def euroc_run(euroc_micro: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The pipeline's results on EuRoC V1_01 micro as recorded."""
    out = tmp_path_factory.mktemp("euroc") / "run"
    summary = run_sequence(euroc_micro, out, PipelineConfig(run=RunConfig(checkpoint_every=0)), plots=False)
    assert summary.n_frames == 95
    return out


def _static_figures(out: Path) -> tuple[float, float, float, int]:
    """Median stereo landmarks, median matched landmarks, largest camera motion (m), area changes of a run."""
    rows = read_csv(out / "frames.csv")
    _, T = read_tum(out / "trajectory.tum")
    return (
        float(np.median([float(r["n_stereo"]) for r in rows])),
        float(np.median([float(r["n_matched"]) for r in rows[1:]])),
        float(np.max(np.linalg.norm(T[:, :3, 3] - T[0, :3, 3], axis=1))),
        sum(r["new_area"] == "1" for r in rows),
    )


def test_real_static_euroc_no_split_and_no_drift(euroc_run: Path) -> None:
    """EuRoC V1_01 micro (the platform stands still): no area change, camera drift below 2 cm."""
    rig = json.loads((euroc_run / "run.json").read_text())["rig"]
    assert rig["rectified_input"] is False and rig["image_size"] == "752x480"  # raw images, rectified here
    _, _, drift_m, splits = _static_figures(euroc_run)
    assert splits == 0 and drift_m < 0.02


def test_low_contrast_euroc_keeps_its_landmarks(euroc_micro: Path, euroc_run: Path, tmp_path: Path) -> None:
    """The same frames at 1/4 contrast plus noise σ 1.5: at least 80 % of the stereo and matched landmarks per
    frame (medians), drift below 2 cm, no split. Without the contrast normalisation the medians drop to 52 %
    and 38 % (benchmarks/bench_low_contrast.py)."""
    from vision_submaps.datasets.degrade import low_contrast_copy

    low = low_contrast_copy(euroc_micro, tmp_path / "low", factor=4.0, noise_sigma=1.5, seed=0)
    out = tmp_path / "run"
    run_sequence(low, out, PipelineConfig(run=RunConfig(checkpoint_every=0)), plots=False)
    stereo0, matched0, _, _ = _static_figures(euroc_run)
    stereo, matched, drift_m, splits = _static_figures(out)
    assert stereo >= 0.8 * stereo0, (stereo, stereo0)
    assert matched >= 0.8 * matched0, (matched, matched0)
    assert drift_m < 0.02 and splits == 0
