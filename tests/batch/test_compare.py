"""``compare`` on the engine: on a 2-worker LocalCluster the same runs, ``compare.json`` and printed lines as
one run after the other in this process, told in the order of the cases and methods."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from tests.batch.plans import FAST, SMALL_CAMERA, same_outputs
from vision_submaps.batch.compare import compare
from vision_submaps.batch.engine import Engine
from vision_submaps.cli import app
from vision_submaps.core.errors import ConfigError
from vision_submaps.evaluation.experiments import CaseRun
from vision_submaps.synthetic import generate
from vision_submaps.synthetic.camera import CameraConfig

CASES = [("ring", "loop"), ("two_rooms", "through")]
METHODS = ["default", "paper"]
#: Every 40th frame of each case, 6 frames at 320x240 (ring/loop as in the batch plans).
RENDER: dict[str, Any] = {"frames": 6, "stride": 40, "camera": CameraConfig(**SMALL_CAMERA)}


def _line(r: CaseRun) -> str:
    rep = r.report["transitions"]
    return f"{r.world}/{r.trajectory} {r.method}: F1 {rep['f1']:.2f}, false splits {len(rep['false_splits'])}"


def test_compare_on_the_cluster_is_the_serial_loop(
    engine: Engine[Any, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    told: list[CaseRun] = []
    runs, summary = compare(CASES, METHODS, tmp_path / "cluster", engine, FAST, told.append, RENDER)
    assert [(r.world, r.method) for r in told] == [(w, m) for w, _ in CASES for m in METHODS]
    assert runs == told
    for w, t in CASES:  # one front end per case, computed by the first method's run
        (cache,) = (tmp_path / "cluster" / f"{w}-{t}").glob("frontend-*")
        assert len(list(cache.glob("*.npz"))) == 6
    # The command, one run after the other in this process (the render options given through the cache).
    cached = generate.cached_sequence
    monkeypatch.setattr(generate, "cached_sequence", lambda w, t, **kw: cached(w, t, **{**RENDER, **kw}))
    args = [a for w, t in CASES for a in ("--case", f"{w}/{t}")] + [
        a for m in METHODS for a in ("--method", m)
    ]
    serial = tmp_path / "serial"
    done = CliRunner().invoke(
        app,
        ["compare", *args, *(a for s in FAST for a in ("--set", s)), "--workers", "1", "--out", str(serial)],
    )
    assert done.exit_code == 0, done.output
    lines = done.output.splitlines()
    assert lines[: len(told)] == [_line(r) for r in told]
    assert f"written {serial / 'compare.json'}" in done.output.replace("\n", "")  # folded by the width
    for r in told:
        same_outputs(serial / r.results.relative_to(tmp_path / "cluster"), r.results)
    assert json.loads((serial / "compare.json").read_text())["summary"] == json.loads(json.dumps(summary))


def test_compare_refuses_an_unknown_method_before_running(engine: Engine[Any, Any], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown method 'nope'"):
        compare(CASES, ["default", "nope"], tmp_path, engine)
    assert not tmp_path.joinpath("ring-loop").exists()
