"""One task of a batch: ``run`` + ``evaluate`` of one sequence with one configuration, written atomically.

:func:`run_task` is what a worker executes. The run goes into a hidden folder beside its place
(``DIR/<sequence>/.<config-id>.partial-*``) and is renamed to ``DIR/<sequence>/<config-id>/`` only when it
finished, so a task cut short (a failure, a killed worker) never leaves a folder that counts as done; the
evaluation is then written into it as ``evaluate`` writes it (``evaluation.json`` at the given tolerance and
the cut plot redrawn with the truth). A task whose folder's ``run.json`` says ``finished`` is only
evaluated again (:func:`is_finished`; ``--resume``).

A task never raises: whatever goes wrong (an unreadable sequence, a bug) comes back as a
:class:`TaskResult` with state ``failed`` and the error, so the other tasks go on.
"""

from __future__ import annotations

import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vision_submaps.core.formats import StagedFolder, write_json
from vision_submaps.evaluation.config import EvaluationConfig
from vision_submaps.evaluation.evaluate import evaluate_results
from vision_submaps.evaluation.results import read_results
from vision_submaps.run.plots import plot_with_truth
from vision_submaps.run.runner import run_sequence

from .plan import Task
from .sources import local_copy

#: The tolerances of the summary (metres of travel); the last one is that of ``evaluation.json``.
TOLERANCES_M = (0.5, 1.0)


@dataclass(frozen=True)
class TaskResult:
    """What a task gives back: its state, its scores and, when it failed, the error.

    Attributes:
        sequence: the sequence's name.
        config_id: the configuration's id.
        state: ``finished``, ``resumed`` (finished before, only evaluated) or ``failed``.
        scores: the summary's columns of the task (:func:`scores`); empty when it failed.
        error: one line, ``Type: message``, when it failed.
        details: the traceback of a failure.
        seconds: wall time of the task.
    """

    sequence: str
    config_id: str
    state: str
    scores: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    details: str = ""
    seconds: float = 0.0


def task_folder(out_root: str | Path, task: Task) -> Path:
    """``DIR/<sequence>/<config-id>``."""
    return Path(out_root) / task.sequence / task.config_id


def is_finished(folder: Path) -> bool:
    """Whether the folder holds a finished run (its ``run.json`` says ``finished``)."""
    try:
        return json.loads((folder / "run.json").read_text()).get("state") == "finished"
    except (OSError, ValueError):
        return False


def run_task(task: Task, out_root: str, resume: bool = False) -> TaskResult:
    """Run and evaluate one task (see the module docstring); never raises."""
    started = time.perf_counter()
    out = task_folder(out_root, task)
    try:
        state = "resumed" if resume and is_finished(out) else "finished"
        read = 0  # pairs whose front end was in the shared cache when the run started
        if state == "finished":
            if task.frontend_cache is not None and Path(task.frontend_cache).is_dir():
                read = len(list(Path(task.frontend_cache).glob("*.npz")))
            _run_atomically(task, out)
        result = scores(out, task, evaluate_task(out, task))
        if state == "finished" and read:
            result["frontend"] = "shared" if read >= (result.get("frames") or 0) else "partly shared"
        return TaskResult(task.sequence, task.config_id, state, result, seconds=time.perf_counter() - started)
    except Exception as exc:  # noqa: BLE001 - a task's failure is its result, the others go on
        return TaskResult(
            task.sequence,
            task.config_id,
            "failed",
            error=f"{type(exc).__name__}: {exc}".replace("\n", " "),
            details=traceback.format_exc(),
            seconds=time.perf_counter() - started,
        )


def _run_atomically(task: Task, out: Path) -> None:
    """``run`` into a hidden folder beside ``out``, moved to ``out`` once finished."""
    with StagedFolder(out, overwrite=True) as stage:
        run_sequence(
            local_copy(task.source),
            stage.path,
            task.pipeline_config(),
            overwrite=True,
            max_frames=task.max_frames,
            frontend_cache=task.frontend_cache,
        )


def evaluate_task(out: Path, task: Task) -> dict[float, dict[str, Any]]:
    """The task's evaluation at every tolerance of :data:`TOLERANCES_M` (none without a truth); the last one
    written as ``evaluate`` writes it (``evaluation.json``, the cut plot with the true transitions)."""
    if task.truth is None:
        return {}
    loaded = read_results(out)
    truth = local_copy(task.truth)
    reports = {
        tol: evaluate_results(out, truth, EvaluationConfig(tolerance_m=tol), loaded=loaded)
        for tol in TOLERANCES_M
    }
    main = reports[TOLERANCES_M[-1]]
    write_json(out / "evaluation.json", main)
    plot_with_truth(out, loaded, main)
    return reports


def scores(out: Path, task: Task, reports: dict[float, dict[str, Any]]) -> dict[str, Any]:
    """The summary's columns of a task: transitions, found, false splits and F1 at each tolerance, the
    median |error|, ATE (% of travel) and frames/s, and what the totals need (matched and detected
    counts, every |error|, frames and run time). :func:`run_task` adds ``frontend`` (``shared``, ``partly
    shared``) when the run read its front end from another task's cache: its frames/s are then those of the
    later stages."""
    run = json.loads((out / "run.json").read_text())
    row: dict[str, Any] = {
        "frames": run.get("frames_done"),
        "fps": run.get("fps"),
        "run_seconds": run.get("wall_time_s"),
        "local_maps": run.get("local_maps"),
        "detected": run.get("area_changes"),
    }
    if not reports:
        return row
    main = reports[TOLERANCES_M[-1]]
    tr = main["transitions"]
    errors = [abs(e["error_m"]) for e in tr["per_transition"] if e.get("error_m") is not None]
    ate = (main.get("trajectory") or {}).get("ate_percent_of_travel")
    row.update(
        transitions=tr["n_true"],
        detected=tr["n_detected"],
        found=len(errors),
        false=len(tr["false_splits"]),
        median_abs_error_m=tr.get("median_abs_error_m"),
        ate_percent=ate,
        abs_errors_m=errors,
    )
    for tol, rep in reports.items():
        per = rep["transitions"]["per_transition"]
        row[f"matched@{tol}"] = sum(1 for e in per if e.get("detected_frame") is not None)
        row[f"f1@{tol}"] = rep["transitions"]["f1"]
    return row
