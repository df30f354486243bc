"""Batches on a real dask LocalCluster (2 single-threaded worker processes): the outputs of ``run`` and
``evaluate``, a killed worker, an unreadable sequence, ``--resume``."""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path
from typing import Any

from typer.testing import CliRunner

from tests.batch.plans import SEQUENCES, same_outputs, write_plan
from tests.batch.workloads import WAITS, check_waits, logged
from vision_submaps.batch.batch import BatchResult, run_batch
from vision_submaps.batch.engine import Engine
from vision_submaps.batch.plan import Task, load_plan
from vision_submaps.batch.summary import TOTAL
from vision_submaps.batch.tasks import task_folder
from vision_submaps.cli import app
from vision_submaps.core.formats import read_csv
from vision_submaps.evaluation import EvaluationConfig, evaluate_results

runner = CliRunner()


def test_outputs_are_those_of_run_and_evaluate(
    batch_2x2: tuple[Path, BatchResult], plan_2x2: list[Task], tmp_path: Path
) -> None:
    out, result = batch_2x2
    assert [r.state for r in result.results] == ["finished"] * 4
    for task in plan_2x2:
        ref = tmp_path / task.sequence / task.config_id
        sets = [a for o in task.overrides for a in ("--set", o)]
        done = runner.invoke(app, ["run", task.source, "--out", str(ref), *sets])
        assert done.exit_code == 0, done.output
        assert task.truth is not None
        done = runner.invoke(app, ["evaluate", str(ref), "--truth", task.truth])
        assert done.exit_code == 0, done.output
        same_outputs(task_folder(out, task), ref)
    assert not list(out.rglob(".*partial*"))


def test_summary_matches_evaluate_on_each_folder(
    batch_2x2: tuple[Path, BatchResult], plan_2x2: list[Task]
) -> None:
    out, result = batch_2x2
    table = read_csv(out / "summary.csv")
    assert len(table) == 6  # 2 configurations × (2 sequences + totals)
    for task in plan_2x2:
        folder = task_folder(out, task)
        assert task.truth is not None
        rep = {
            tol: evaluate_results(folder, task.truth, EvaluationConfig(tolerance_m=tol)) for tol in (0.5, 1.0)
        }
        (row,) = [r for r in table if r["sequence"] == task.sequence and r["config"] == task.config_id]
        tr = rep[1.0]["transitions"]
        assert int(row["transitions"]) == tr["n_true"] > 0
        assert int(row["detected"]) == tr["n_detected"]
        assert int(row["false"]) == len(tr["false_splits"])
        assert int(row["found"]) == tr["n_true"] - len(tr["missed"])
        assert row["f1@1.0"] == f"{tr['f1']:.2f}" and row["f1@0.5"] == f"{rep[0.5]['transitions']['f1']:.2f}"
        median = tr["median_abs_error_m"]
        assert row["median_abs_error_m"] == ("" if median is None else f"{median:.2f}")
        assert row["ate_percent"] == f"{rep[1.0]['trajectory']['ate_percent_of_travel']:.2f}"
        run = json.loads((folder / "run.json").read_text())
        assert row["fps"] == f"{run['fps']:.1f}" and row["state"] == "finished" and row["error"] == ""
    totals = [r for r in table if r["sequence"] == TOTAL]
    assert [r["state"] for r in totals] == ["2 done", "2 done"]
    for t in totals:
        mine = [r for r in table if r["config"] == t["config"] and r["sequence"] != TOTAL]
        assert int(t["transitions"]) == sum(int(r["transitions"]) for r in mine)
        assert int(t["false"]) == sum(int(r["false"]) for r in mine)
    assert float(totals[0]["f1@1.0"]) >= float(totals[1]["f1@1.0"])  # sorted by F1
    batch = json.loads((out / "batch.json").read_text())
    assert [t["state"] for t in batch["tasks"]] == ["finished"] * 4 and "dask" in batch["engine"]


def test_a_killed_worker_s_task_is_run_again(
    batch_2x2: tuple[Path, BatchResult], engine: Engine[Task, Any], tmp_path: Path
) -> None:
    plan = write_plan(tmp_path / "plan", SEQUENCES[:1], ["default", "paper"])
    tasks = load_plan(plan).tasks()
    out = tmp_path / "out"
    client = engine.client
    killed: list[str] = []  # the partial folders that were being written when the worker was killed

    def kill_a_worker_mid_run() -> None:
        """Kill one worker once every worker with a task is in the middle of its run (each run is written
        to a partial folder until it finished). Killing a second worker would kill the first one's task
        again, on the worker it was moved to: that task would rightly fail."""
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            partial = list(out.glob("*/.*.partial-*"))
            busy = [w for w, keys in client.processing().items() if keys]
            if partial and len(partial) == len(busy):
                os.kill(client.run(os.getpid, workers=busy[:1])[busy[0]], signal.SIGKILL)
                killed.extend(p.name for p in partial)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_a_worker_mid_run)
    killer.start()
    result = run_batch(tasks, out, engine)
    killer.join()
    assert killed, "no run was seen in progress"
    assert [r.state for r in result.results] == ["finished", "finished"]
    for task in tasks:  # the same outputs as the batch that ran undisturbed
        same_outputs(task_folder(out, task), task_folder(batch_2x2[0], task))
    assert not list(out.rglob(".*partial*"))  # the killed runs' partial folders removed
    deadline = time.monotonic() + 60  # the nannies restart the killed workers
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)


def test_an_unreadable_sequence_fails_alone(
    batch_2x2: tuple[Path, BatchResult], engine: Engine[Task, Any], tmp_path: Path
) -> None:
    broken = tmp_path / "broken"
    (broken / "mav0" / "cam0").mkdir(parents=True)
    (broken / "mav0" / "cam0" / "data.csv").write_text("not, a, camera index\n")
    plan = write_plan(tmp_path / "plan", [str(broken), SEQUENCES[0]], ["default"])
    tasks = load_plan(plan).tasks()
    out = tmp_path / "out"
    result = run_batch(tasks, out, engine)
    assert [r.state for r in result.results] == ["failed", "finished"]
    error = result.results[0].error
    assert "broken" in error and error.split(":")[0].endswith("Error")
    assert not task_folder(out, tasks[0]).exists()
    same_outputs(task_folder(out, tasks[1]), task_folder(batch_2x2[0], tasks[1]))
    (failed,) = [r for r in read_csv(out / "summary.csv") if r["sequence"] == "broken"]
    assert failed["state"] == "failed" and failed["error"] == error and failed["f1@1.0"] == ""
    (total,) = [r for r in read_csv(out / "summary.csv") if r["sequence"] == TOTAL]
    assert total["state"] == "1 done, 1 failed"
    details = json.loads((out / "batch.json").read_text())["tasks"][0]
    assert details["error"] == error and "Traceback" in details["details"]


def test_resume_runs_only_what_is_not_finished(
    batch_2x2: tuple[Path, BatchResult],
    plan_2x2: list[Task],
    engine: Engine[Task, Any],
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    shutil.copytree(batch_2x2[0], out)
    run_json = {t.key: (task_folder(out, t) / "run.json").read_bytes() for t in plan_2x2}
    (task_folder(out, plan_2x2[2]) / "run.json").write_text(json.dumps({"state": "running"}))  # cut short
    result = run_batch(plan_2x2, out, engine, resume=True)
    assert [r.state for r in result.results] == ["resumed", "resumed", "finished", "resumed"]
    for i in (0, 1, 3):  # not run again
        assert (task_folder(out, plan_2x2[i]) / "run.json").read_bytes() == run_json[plan_2x2[i].key]
    for t in plan_2x2:
        same_outputs(task_folder(out, t), task_folder(batch_2x2[0], t))

    def scores(path: Path) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k not in ("fps", "state", "frontend")} for r in read_csv(path)]

    assert scores(out / "summary.csv") == scores(batch_2x2[0] / "summary.csv")
    # --resume kept the front-end caches: the task run again read its front end; the resumed ones keep
    # what the first batch said of theirs.
    frontend = {(r["sequence"], r["config"]): r["frontend"] for r in read_csv(out / "summary.csv")}
    before = {(r["sequence"], r["config"]): r["frontend"] for r in read_csv(batch_2x2[0] / "summary.csv")}
    rerun = (plan_2x2[2].sequence, plan_2x2[2].config_id)
    assert frontend[rerun] == "shared" and before[rerun] == ""
    assert {k: v for k, v in frontend.items() if k != rerun} == {
        k: v for k, v in before.items() if k != rerun
    }


def test_cli_batch(plan_2x2: list[Task], tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan", SEQUENCES[:1], ["paper"])
    out = tmp_path / "out"
    done = runner.invoke(app, ["batch", str(plan), "--out", str(out), "--workers", "1"])
    assert done.exit_code == 0, done.output
    assert "1 task(s): 1 sequence(s) × 1 configuration(s)" in done.output and "ring-loop" in done.output
    header = next(line for line in done.output.splitlines() if line.lstrip().startswith("sequence"))
    assert header.split()[-3:] == ["|err|m", "ATE%", "fps"]  # not cropped at 80 columns
    (row, total) = read_csv(out / "summary.csv")
    assert row["sequence"] == "ring-loop" and row["state"] == "finished" and total["sequence"] == TOTAL
    bad = write_plan(tmp_path / "bad", ["nowhere"], ["default"])
    done = runner.invoke(app, ["batch", str(bad), "--out", str(out)])
    assert done.exit_code == 1 and "nowhere does not exist" in done.output


def test_on_the_cluster_an_item_starts_after_the_one_it_waits_for(
    engine: Engine[int, int], tmp_path: Path
) -> None:
    got = engine.map(logged, range(5), args=(str(tmp_path),), on_error=lambda i, e: -1, after=WAITS)
    assert got == [0, 1, 2, -1, 4]
    check_waits(tmp_path, WAITS)


def test_configurations_of_one_front_end_share_it(batch_2x2: tuple[Path, BatchResult]) -> None:
    """The 2 × 2 plan's two detectors share each sequence's front end: one cache per sequence, filled by the
    first task, read by the second (whose outputs are those of ``run``, test above)."""
    out, result = batch_2x2
    caches = sorted(p.parent for p in (out / ".frontend").glob("*/*/000000.npz"))
    assert len(caches) == 2
    assert {t.frontend_cache for t in result.tasks} == {str(c) for c in caches}
    for task in result.tasks:
        run = json.loads((task_folder(out, task) / "run.json").read_text())
        assert task.frontend_cache is not None
        assert len(list(Path(task.frontend_cache).glob("*.npz"))) == run["frames_done"]
    # The summary says which runs read their front end (the second detector of each sequence).
    table = read_csv(out / "summary.csv")
    shared = {(r["sequence"], r["config"]) for r in table if r["frontend"] == "shared"}
    assert shared == {(t.sequence, t.config_id) for t in result.tasks[1::2]}
