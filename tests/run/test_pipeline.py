"""The whole pipeline on a short rendered sequence: outputs, trajectory accuracy, bad input, resume, CLI."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from vision_submaps.areas.config import AreaConfig
from vision_submaps.cli import app
from vision_submaps.core.errors import ConfigError, OutputError, SequenceError
from vision_submaps.core.formats import read_csv, read_ply, read_tum
from vision_submaps.datasets import SequenceWriter, open_sequence
from vision_submaps.evaluation.evaluate import evaluate_results
from vision_submaps.run.pipeline import PipelineConfig, RunConfig
from vision_submaps.run.results import FRAME_COLUMNS
from vision_submaps.run.runner import run_sequence
from vision_submaps.synthetic import CameraConfig
from vision_submaps.synthetic.generate import render_sequence

runner = CliRunner()


@pytest.fixture(scope="module")
def short_sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The room → corridor world at 5 fps (every 4th frame), its first 70 frames (~10 m of travel), at 320x240
    (the run's plumbing does not depend on the image size; the default size is run in tests/mapping and by
    the validation table)."""
    out = tmp_path_factory.mktemp("seq") / "office"
    return render_sequence(
        "office_corridor",
        "room_to_corridor",
        out,
        frames=70,
        stride=4,
        workers=1,
        camera=CameraConfig(width=320, height=240, focal_px=200.0),
    )


#: What the front end's prefetch calls returned during ``short_run``: whether the right image was sent to the
#: worker process, and whether each pair took its prefetched image (test_prefetched_right_images_give_the_same_run).
PREFETCHES: dict[str, list[bool]] = {"sent": [], "used": []}


@pytest.fixture(scope="module")
def short_run(short_sequence: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The whole sequence at the defaults (checkpoints every 25 frames), the prefetches counted, its front-end
    output stored in the cache ``frontend-cache`` beside the results folder."""
    from vision_submaps.frontend.stereo import StereoFrontend

    prefetch, take = StereoFrontend.prefetch, StereoFrontend._take_prefetched

    def counted(self: StereoFrontend, left: np.ndarray, right: np.ndarray) -> bool:
        PREFETCHES["sent"].append(prefetch(self, left, right))
        return PREFETCHES["sent"][-1]

    def taken(self: StereoFrontend, left: np.ndarray, right: np.ndarray, rcfg: Any) -> Any:
        pre = take(self, left, right, rcfg)
        PREFETCHES["used"].append(pre is not None)
        return pre

    out = tmp_path_factory.mktemp("run") / "results"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(StereoFrontend, "prefetch", counted)
        mp.setattr(StereoFrontend, "_take_prefetched", taken)
        run_sequence(
            short_sequence,
            out,
            PipelineConfig(run=RunConfig(checkpoint_every=25)),
            frontend_cache=out.parent / "frontend-cache",
        )
    return out


def test_outputs_and_columns(short_run: Path) -> None:
    rows = read_csv(short_run / "frames.csv")
    assert len(rows) == 70
    assert list(rows[0]) == list(FRAME_COLUMNS)
    assert all(int(r["n_stereo"]) > 0 for r in rows)
    assert sum(int(r["predicted_only"]) for r in rows) == 0
    t, T = read_tum(short_run / "trajectory.tum")
    assert len(t) == 70 and np.allclose(T[0], np.eye(4), atol=1e-9)  # world = first camera
    assert np.allclose(t, [float(r["timestamp_s"]) for r in rows])
    ply = read_ply(short_run / "landmarks.ply")
    assert len(ply["x"]) > 50 and set(ply) >= {"x", "y", "z", "landmark_id", "local_map"}
    maps = json.loads((short_run / "local_maps.json").read_text())
    assert maps["local_maps"][0]["id"] == 0 and maps["local_maps"][0]["first_frame"] == 0
    assert set(np.concatenate([m["landmark_ids"] for m in maps["local_maps"]]).tolist()) == set(
        ply["landmark_id"].tolist()
    )
    run = json.loads((short_run / "run.json").read_text())
    assert run["state"] == "finished" and run["frames_done"] == 70 and "config" in run and "version" in run
    assert run["rig"]["rectified_input"] is True  # the synthetic sequence is recorded rectified
    # Every 4th frame of the 20 Hz render: 5 Hz, so the detector's 12 partitions (at 20 Hz) become its 6.
    assert abs(run["rate_hz"] - 5.0) < 1e-6 and run["persist_runs_at_rate"] == 6
    for name in ("ncut_lambda2.png", "map_topdown.png"):
        assert (short_run / "plots" / name).stat().st_size > 10_000
    assert not (short_run / "checkpoint.pkl").exists()


def test_trajectory_accuracy(short_run: Path, short_sequence: Path) -> None:
    """ATE RMSE ≤ 1 % of the distance travelled on the rendered world (exact ground truth)."""
    rep = evaluate_results(short_run, short_sequence)
    traj = rep["trajectory"]
    assert traj["travelled_m"] > 8.0
    assert traj["ate_percent_of_travel"] < 1.0


def test_refuses_existing_results_and_bad_config(
    short_sequence: Path, short_run: Path, tmp_path: Path
) -> None:
    with pytest.raises(OutputError, match="exists"):
        run_sequence(short_sequence, short_run, max_frames=2)
    with pytest.raises(OutputError, match="nothing to resume"):
        run_sequence(short_sequence, tmp_path / "fresh", resume=True)
    result = runner.invoke(
        app, ["run", str(short_sequence), "--out", str(tmp_path / "r"), "--set", "areas.nope=1"]
    )
    assert result.exit_code == 1 and "unknown configuration key 'areas.nope'" in result.output
    with pytest.raises(ConfigError, match="unknown area detector 'nope'"):
        AreaConfig(detector="nope")


def test_interrupted_run_resumes_to_the_same_output(
    short_sequence: Path, short_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "interrupted"

    def stop_at_30(done: int, total: int, fps: float) -> None:
        if done == 30:
            raise KeyboardInterrupt

    # The first 40 frames, stopped after 30, resumed from the checkpoint after frame 25.
    with pytest.raises(KeyboardInterrupt):
        run_sequence(
            short_sequence,
            out,
            PipelineConfig(run=RunConfig(checkpoint_every=25)),
            max_frames=40,
            progress=stop_at_30,
        )
    assert json.loads((out / "run.json").read_text())["state"] == "interrupted"
    assert len(read_csv(out / "frames.csv")) == 30  # nothing already processed is lost
    # The checkpoint is refused for another sequence and for another configuration, and stays usable.
    other = dataclasses.replace(
        open_sequence(short_sequence), frames=open_sequence(short_sequence).frames[:60]
    )
    with pytest.raises(OutputError, match="another sequence"):
        run_sequence(other, out, resume=True)
    with pytest.raises(OutputError, match="keeps the configuration"):
        run_sequence(short_sequence, out, PipelineConfig(run=RunConfig(checkpoint_every=7)), resume=True)
    run_sequence(
        short_sequence, out, PipelineConfig(run=RunConfig(checkpoint_every=25)), max_frames=40, resume=True
    )
    a = read_csv(out / "frames.csv")
    b = read_csv(short_run / "frames.csv")[:40]  # the run is causal: its first 40 frames are those of 40
    keys = [c for c in FRAME_COLUMNS if not c.startswith("t_")]  # timings differ, nothing else may
    assert len(a) == 40 and [[r[k] for k in keys] for r in a] == [[r[k] for k in keys] for r in b]
    tum = (short_run / "trajectory.tum").read_text().splitlines(keepends=True)
    assert (out / "trajectory.tum").read_text() == "".join(tum[:41])  # the header line, then 40 poses


def test_cli_run_and_evaluate(short_sequence: Path, tmp_path: Path) -> None:
    out = tmp_path / "cli"
    result = runner.invoke(
        app, ["run", str(short_sequence), "--out", str(out), "--max-frames", "12", "--detector", "paper"]
    )
    assert result.exit_code == 0, result.output
    assert "12 frames" in result.output
    assert json.loads((out / "run.json").read_text())["config"]["areas"]["detector"] == "paper"
    result = runner.invoke(app, ["evaluate", str(out), "--truth", str(short_sequence)])
    assert result.exit_code == 0, result.output
    assert (out / "evaluation.json").is_file() and "ATE" in result.output
    empty = tmp_path / "empty"
    empty.mkdir()
    result = runner.invoke(app, ["evaluate", str(empty), "--truth", str(short_sequence)])
    assert result.exit_code == 1 and "frames.csv not found" in result.output


def test_a_run_without_plots_and_its_evaluation(short_sequence: Path, tmp_path: Path) -> None:
    """``run.plots=false`` (e.g. for a sweep of many runs): every output but the plots, and ``evaluate`` draws
    none either; ``run_sequence(..., plots=...)`` overrides the configuration either way."""
    out = tmp_path / "noplots"
    sets = ["--set", "run.plots=false", "--set", "run.checkpoint_every=0", "--max-frames", "6"]
    result = runner.invoke(app, ["run", str(short_sequence), "--out", str(out), *sets])
    assert result.exit_code == 0, result.output
    assert {"frames.csv", "trajectory.tum", "landmarks.ply", "local_maps.json", "run.json"} <= {
        p.name for p in out.iterdir()
    }
    assert not list(out.rglob("*.png"))
    assert json.loads((out / "run.json").read_text())["config"]["run"]["plots"] is False
    result = runner.invoke(app, ["evaluate", str(out), "--truth", str(short_sequence)])
    assert result.exit_code == 0, result.output
    assert (out / "evaluation.json").is_file() and not list(out.rglob("*.png"))
    run_sequence(
        short_sequence,
        tmp_path / "b",
        PipelineConfig(run=RunConfig(checkpoint_every=0)),
        max_frames=6,
        plots=False,
    )
    assert read_csv(tmp_path / "b" / "frames.csv") and not list((tmp_path / "b").rglob("*.png"))
    no_plots = PipelineConfig(run=RunConfig(checkpoint_every=0, plots=False))
    run_sequence(short_sequence, tmp_path / "c", no_plots, max_frames=2, plots=True)
    assert (tmp_path / "c" / "plots" / "ncut_lambda2.png").stat().st_size > 10_000


def test_a_short_run_starts_no_worker_process(
    short_sequence: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs of fewer pairs to compute than WORKER_MIN_PAIRS (the frames a front-end cache does not hold) leave the
    right images to the front end's thread, and do not start the worker process."""
    import vision_submaps.frontend.stereo as stereo
    from vision_submaps.run.frames import pairs_to_compute

    started: list[int] = []

    class Counted(stereo.ImageWorker):
        def __init__(self, cfg: Any) -> None:
            started.append(1)
            super().__init__(cfg)

    monkeypatch.setattr(stereo, "ImageWorker", Counted)
    cache = tmp_path / "cache"
    cfg = PipelineConfig(run=RunConfig(checkpoint_every=0))
    run_sequence(short_sequence, tmp_path / "a", cfg, max_frames=6, plots=False, frontend_cache=cache)
    assert started == []
    seq = open_sequence(short_sequence)
    assert pairs_to_compute(seq, 0, 6, cache) == 0 and pairs_to_compute(seq, 0, 40, cache) == 34
    assert pairs_to_compute(seq, 2, 40, None) == 38
    # Longer runs start it: the prefetches of test_prefetched_right_images_give_the_same_run go to the worker.


def test_evaluate_redraws_the_cut_plot_with_the_truth(
    short_run: Path, short_sequence: Path, tmp_path: Path
) -> None:
    import shutil

    from vision_submaps.evaluation.results import read_results
    from vision_submaps.run.plots import plot_with_truth

    out = tmp_path / "copy"
    shutil.copytree(short_run, out)
    drawn_by_run = (out / "plots" / "ncut_lambda2.png").read_bytes()
    res = read_results(out)
    rep = evaluate_results(out, short_sequence, loaded=res)
    assert rep == evaluate_results(out, short_sequence)  # the preloaded results give the same report
    path = plot_with_truth(out, res, rep)
    assert path == out / "plots" / "ncut_lambda2.png" and path.stat().st_size > 10_000
    assert path.read_bytes() != drawn_by_run  # redrawn, with the true transitions


def test_single_threaded_libraries_restores_the_limits() -> None:
    import cv2
    from threadpoolctl import threadpool_info

    from vision_submaps.run.runner import single_threaded_libraries

    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    blas = [p["num_threads"] for p in threadpool_info()]
    try:
        with pytest.raises(RuntimeError, match="inside"), single_threaded_libraries():
            assert cv2.getNumThreads() == 1 and all(p["num_threads"] == 1 for p in threadpool_info())
            raise RuntimeError("inside")
        assert cv2.getNumThreads() == 2 and [p["num_threads"] for p in threadpool_info()] == blas
    finally:
        cv2.setNumThreads(before)


def test_recognitions_are_map_changes_but_not_area_changes() -> None:
    from types import SimpleNamespace

    from vision_submaps.run.recorder import RunSeries

    series = RunSeries()
    for frame, new_area, event in (
        (0, 0, "no_cut"),
        (1, 1, "split"),
        (2, 1, "recognised"),
        (3, 1, "reenter"),
    ):
        row = {"ncut": 0.1, "lambda2": 0.2, "local_map": frame, "new_area": bool(new_area), "event": event}
        series.add(SimpleNamespace(frame=frame, row=row, T_world_cam=np.eye(4)))  # type: ignore[arg-type]
    assert series.events == [1, 3] and series.recognitions == [2]


def test_frontend_cache_gives_the_same_run(short_sequence: Path, short_run: Path, tmp_path: Path) -> None:
    """A run fed from the front-end cache (as ``compare`` does) equals the run that filled it; ``short_run``
    filled it, and equals a run without a cache (test_prefetched_right_images_give_the_same_run)."""
    import shutil

    cache = shutil.copytree(short_run.parent / "frontend-cache", tmp_path / "cache")
    assert len(list(cache.glob("*.npz"))) == 70

    def run(name: str) -> Path:
        out = tmp_path / name
        cfg = PipelineConfig(run=RunConfig(checkpoint_every=0))
        run_sequence(short_sequence, out, cfg, max_frames=30, frontend_cache=cache, plots=False)
        return out

    second = run("second")
    # A cache with a gap (a run cut short, or another run's frames): the pairs after the gap are computed in
    # the state the cached pairs left the front end in (sparse-scene settings, corner keypoints).
    for index in range(8, 20):
        (cache / f"{index:06d}.npz").unlink()
    third = run("third")
    keys = [c for c in FRAME_COLUMNS if c not in ("t_map_ms", "t_areas_ms", "t_total_ms")]
    a, b, d = (read_csv(p / "frames.csv") for p in (short_run, second, third))
    a = a[:30]
    assert [[r[k] for k in keys] for r in a] == [[r[k] for k in keys] for r in b]
    keys = [k for k in keys if not k.startswith("t_")]
    assert [[r[k] for k in keys] for r in a] == [[r[k] for k in keys] for r in d]
    assert len(list(cache.glob("*.npz"))) == 70  # the gap filled again
    # The state matters here: the pair before the gap asked for corner keypoints or sparse-scene settings.
    assert int(a[7]["n_stereo"]) < 60 or int(a[7]["n_regions"]) < 100


def test_prefetched_right_images_give_the_same_run(
    short_sequence: Path, short_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The runner sends each next right image to the front end's worker ahead of its pair (``short_run``
    counted it); a run without that (``prefetch_right`` off) and without a front-end cache gives the same
    frames (the first 30)."""
    from vision_submaps.frontend.stereo import StereoFrontend

    sent, used = PREFETCHES["sent"], PREFETCHES["used"]
    # Every pair once the worker process has started (~1.5 s: half of the 69 pairs after the first on a quiet
    # machine), and each one taken by its pair, none dropped.
    assert any(sent) and all(sent[sent.index(True) :])
    assert sum(used) == sum(sent)
    called: list[int] = []
    monkeypatch.setattr(StereoFrontend, "prefetch", lambda self, left, right: called.append(1) or False)
    run_sequence(
        short_sequence,
        tmp_path / "without",
        PipelineConfig(run=RunConfig(checkpoint_every=0, prefetch_right=False)),
        max_frames=30,
        plots=False,
    )
    assert called == []  # switched off: not called
    keys = [c for c in FRAME_COLUMNS if not c.startswith("t_")]
    a, b = (read_csv(p / "frames.csv") for p in (short_run, tmp_path / "without"))
    assert len(a) == 70 and len(b) == 30
    assert [[r[k] for k in keys] for r in a[:30]] == [[r[k] for k in keys] for r in b]


def test_run_records_for_the_viewer(short_sequence: Path, tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    rrd = tmp_path / "run.rrd"
    result = runner.invoke(
        app,
        ["run", str(short_sequence), "--out", str(tmp_path / "r"), "--max-frames", "5", "--rerun", str(rrd)],
    )
    assert result.exit_code == 0, result.output
    assert rrd.stat().st_size > 10_000


@pytest.mark.slow
def test_loop_recognition_changes_the_map_but_is_not_an_area_change(tmp_path: Path) -> None:
    """ring/loop: the lab, re-entered through its other door, is recognised a few metres after the split."""
    from vision_submaps.synthetic import cached_sequence

    seq = cached_sequence("ring", "loop")
    out = tmp_path / "ring"
    summary = run_sequence(seq, out, PipelineConfig(run=RunConfig(checkpoint_every=0)))
    rows = read_csv(out / "frames.csv")
    changed = [int(r["frame"]) for r in rows if r["new_area"] == "1"]
    recognised = [int(r["frame"]) for r in rows if r["event"] == "recognised"]
    assert len(recognised) == 1 and set(recognised) <= set(changed)
    run = json.loads((out / "run.json").read_text())
    assert run["recognition_frames"] == recognised
    assert run["area_change_frames"] == [f for f in changed if f not in recognised]
    assert summary.n_area_changes == run["area_changes"] == 4
    rep = evaluate_results(out, seq)
    assert rep["recognitions"] == recognised
    assert rep["transitions"]["false_splits"] == [] and rep["transitions"]["f1"] == pytest.approx(1.0)


def first_pairs(
    source: Path, out: Path, n: int = 4, right: Callable[[int, np.ndarray], np.ndarray] | None = None
) -> Path:
    """The first ``n`` pairs of a sequence as a new one; ``right(i, image)`` may change the right images."""
    seq = open_sequence(source)
    with SequenceWriter(out, seq.rectified_rig, rate_hz=5.0) as w:
        for i, frame in enumerate(seq):
            if i == n:
                break
            w.add(frame.timestamp_s, frame.left, frame.right if right is None else right(i, frame.right))
    return out


def test_a_skipped_frame_is_reported_on_its_own_line_above_the_progress_bar(
    short_sequence: Path, tmp_path: Path
) -> None:
    copy = first_pairs(short_sequence, tmp_path / "seq")
    gone = open_sequence(copy).frames[1].left_path
    gone.unlink()
    result = runner.invoke(app, ["run", str(copy), "--out", str(tmp_path / "res")])
    assert result.exit_code == 0, result.output
    lines = result.stderr.replace("\r", "\n").splitlines()
    warned = [ln for ln in lines if "do not exist and were skipped" in ln]
    assert len(warned) == 1 and warned[0].startswith("WARNING vision_submaps.datasets.sequence: "), lines
    assert gone.name in warned[0]
    assert "finished: 3 frames" in result.stdout


def test_unrectified_pairs_and_empty_runs_are_refused_before_writing(
    short_sequence: Path, tmp_path: Path
) -> None:
    """Pairs whose right image is 8 rows off (declared rectified), nothing to process, an unknown detector: one
    error each, and no results folder."""
    shifted = first_pairs(short_sequence, tmp_path / "shifted", right=lambda i, im: np.roll(im, 8, axis=0))
    out = tmp_path / "res"
    with pytest.raises(SequenceError, match=r"median \|dy\| = [7-9]\.\d+ px.*NOT rectified"):
        run_sequence(shifted, out)
    assert not out.exists()
    run_sequence(short_sequence, tmp_path / "ok", max_frames=2, plots=False)  # the original pairs pass
    # One off-row pair among good ones (e.g. a repetitive texture fooling the row-free matching) is not enough.
    one_bad = first_pairs(
        short_sequence, tmp_path / "one_bad", right=lambda i, im: np.roll(im, 8, axis=0) if i == 0 else im
    )
    assert run_sequence(one_bad, tmp_path / "one_bad_res", plots=False).state == "finished"
    with pytest.raises(SequenceError, match="nothing to process"):
        run_sequence(short_sequence, out, max_frames=0)
    result = runner.invoke(
        app, ["run", str(short_sequence), "--out", str(out), "--set", "areas.detector=bogus"]
    )
    assert result.exit_code == 1 and "unknown area detector 'bogus'" in result.output
    result = runner.invoke(app, ["run", str(short_sequence), "--out", str(out), "--detector", "foo"])
    assert result.exit_code == 1 and "frame_spectral" in result.output and "paper" in result.output
    assert not out.exists()


def test_the_fast_regions_example_config_runs(small_ring_loop: Path, tmp_path: Path) -> None:
    """``examples/fast_regions.yaml`` sets the half-size detection with full-size regions for both detection
    settings, and a run with it (``run --config``) processes every frame with landmarks in each."""
    from vision_submaps.core.config import load_config

    path = Path(__file__).resolve().parents[2] / "examples" / "fast_regions.yaml"
    cfg = load_config(PipelineConfig, path)
    for rcfg in (cfg.frontend.regions, cfg.frontend.sparse_regions):
        assert rcfg.mser_upsample == 0.5 and rcfg.full_res_regions
    done = CliRunner().invoke(
        app, ["run", str(small_ring_loop), "--out", str(tmp_path / "run"), "--config", str(path), "--set",
              "frontend.experimental.parallel_detect=false"],
    )  # fmt: skip
    assert done.exit_code == 0, done.output
    rows = read_csv(tmp_path / "run" / "frames.csv")
    assert len(rows) == 6
    assert min(int(r["n_stereo"]) for r in rows) >= 10
    used = json.loads((tmp_path / "run" / "run.json").read_text())["config"]["frontend"]
    for section in ("regions", "sparse_regions"):  # the run recorded the settings it ran with
        assert used[section]["experimental"]["mser_upsample"] == 0.5
        assert used[section]["experimental"]["full_res_regions"] is True
