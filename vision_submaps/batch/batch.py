"""A whole batch: the plan's tasks through the engine, the summary table and ``batch.json``.

Output::

    DIR/<sequence>/<config-id>/   one run + evaluation, as ``run`` and ``evaluate`` write it
    DIR/summary.csv               the table (:mod:`~vision_submaps.batch.summary`)
    DIR/batch.json                the plan's tasks (sequence, configuration overrides), each task's state,
                                  scores and, when it failed, its error and traceback
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vision_submaps.core.formats import write_json

from .engine import Engine
from .plan import Task
from .summary import summary_rows, write_summary
from .tasks import TaskResult, run_task, task_folder


@dataclass(frozen=True)
class BatchResult:
    """The tasks, their results (same order) and the summary table's rows."""

    tasks: list[Task]
    results: list[TaskResult]
    rows: list[dict[str, Any]]

    @property
    def failed(self) -> list[TaskResult]:
        """The results of the tasks that failed."""
        return [r for r in self.results if r.state == "failed"]


def run_batch(
    tasks: list[Task],
    out_root: str | Path,
    engine: Engine[Task, TaskResult],
    resume: bool = False,
    on_result: Callable[[Task, TaskResult], None] | None = None,
) -> BatchResult:
    """Run every task on the engine (entered by the caller) and write the summary.

    Args:
        tasks: the plan's tasks (:meth:`~vision_submaps.batch.plan.Plan.tasks`).
        out_root: the output folder ``DIR``.
        engine: where the tasks run.
        resume: skip the runs of finished tasks (their ``run.json`` says ``finished``; they are only
            evaluated again) and run the others.
        on_result: told each task's result as it arrives.
    """
    out = Path(out_root)
    out.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(out, tasks)
    if not resume:
        for t in tasks:  # a fresh batch replaces every run of the plan: no result of an earlier one is left
            if task_folder(out, t).exists():
                shutil.rmtree(task_folder(out, t))

    def report(i: int, result: TaskResult) -> None:
        if on_result is not None:
            on_result(tasks[i], result)

    results = engine.map(run_task, tasks, args=(str(out), resume), on_error=_engine_failure, on_result=report)
    _remove_leftovers(out, tasks)  # those of tasks whose worker was killed (each ran again)
    rows = summary_rows(tasks, results)
    write_summary(out, rows)
    write_json(
        out / "batch.json",
        {
            "engine": engine.note,
            "tasks": [{**asdict(t), **asdict(r)} for t, r in zip(tasks, results, strict=True)],
        },
    )
    return BatchResult(tasks, results, rows)


def _engine_failure(task: Task, exc: BaseException) -> TaskResult:
    """The result of a task that did not come back (its worker died twice, or the engine failed)."""
    message = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    return TaskResult(task.sequence, task.config_id, "failed", error=message)


def _remove_leftovers(out: Path, tasks: list[Task]) -> None:
    """Partial folders of tasks cut short in an earlier batch (their runs never finished)."""
    for seq in {t.sequence for t in tasks}:
        folder = out / seq
        for stale in folder.glob(".*.partial-*") if folder.is_dir() else []:
            shutil.rmtree(stale, ignore_errors=True)
