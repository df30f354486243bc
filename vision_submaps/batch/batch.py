"""A whole batch: the plan's tasks through the engine, the summary table and ``batch.json``.

Output::

    DIR/<sequence>/<config-id>/   one run + evaluation, as ``run`` and ``evaluate`` write it
    DIR/summary.csv               the table (:mod:`~vision_submaps.batch.summary`)
    DIR/batch.json                the plan's tasks (sequence, configuration overrides), each task's state,
                                  scores and, when it failed, its error and traceback
    DIR/.frontend/<sequence>/<key>/   the front-end output of the sequence's pairs, shared by its
                                  configurations of one front end (may be deleted at any time)

A sequence's front end (regions, descriptors, stereo matches, range scans: most of a run's time) depends only
on its frames and the ``frontend`` settings (:func:`~vision_submaps.evaluation.experiments.frontend_key`), so
the configurations of a sweep over later stages (area detector, its thresholds, the mapper) do not compute it
again: the first task of each sequence and front end runs it and stores it (:func:`share_front_ends`), the
others start when it has finished and read it, as ``compare`` does. A run fed from that cache writes what it
would have written without one (timings aside). A fresh batch deletes the plan's sequences' caches first
(the frames on disk may have changed); ``--resume`` keeps them.
"""

from __future__ import annotations

import json
import shutil
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from vision_submaps.core.formats import write_json
from vision_submaps.evaluation.experiments import frontend_key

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
    share_frontend: bool = True,
) -> BatchResult:
    """Run every task on the engine (entered by the caller) and write the summary.

    Args:
        tasks: the plan's tasks (:meth:`~vision_submaps.batch.plan.Plan.tasks`).
        out_root: the output folder ``DIR``.
        engine: where the tasks run.
        resume: skip the runs of finished tasks (their ``run.json`` says ``finished``; they are only
            evaluated again) and run the others.
        on_result: told each task's result as it arrives.
        share_frontend: compute each sequence's front end once per front-end configuration (module
            docstring); False: every task computes its own.
    """
    out = Path(out_root)
    out.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(out, tasks)
    if not resume:
        for t in tasks:  # a fresh batch replaces every run of the plan: no result of an earlier one is left
            if task_folder(out, t).exists():
                shutil.rmtree(task_folder(out, t))
        for seq in {t.sequence for t in tasks}:
            shutil.rmtree(out / FRONTEND_DIR / seq, ignore_errors=True)
    tasks, after = share_front_ends(tasks, out) if share_frontend else (tasks, None)

    def report(i: int, result: TaskResult) -> None:
        if on_result is not None:
            on_result(tasks[i], result)

    earlier = _earlier_frontends(out) if resume else {}
    results = engine.map(
        run_task, tasks, args=(str(out), resume), on_error=_engine_failure, on_result=report, after=after
    )
    # A resumed run read its front end as the earlier batch.json says.
    results = [
        replace(r, scores={**r.scores, "frontend": earlier[(t.sequence, t.config_id)]})
        if r.state == "resumed" and earlier.get((t.sequence, t.config_id))
        else r
        for t, r in zip(tasks, results, strict=True)
    ]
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


#: The shared front-end caches, below the output folder.
FRONTEND_DIR = ".frontend"


def share_front_ends(tasks: list[Task], out: Path) -> tuple[list[Task], list[int | None]]:
    """The tasks with their shared front-end caches, and which task each one waits for.

    Tasks of one sequence whose configurations give the same front end (:func:`frontend_key`) form a group;
    in a group of two or more, every task reads and extends ``DIR/.frontend/<sequence>/<key>``, and all but
    the first wait for the first, which fills it. A task alone in its group computes its front end without
    a cache.
    """
    keys = [(t.sequence, frontend_key(t.pipeline_config())) for t in tasks]
    first: dict[tuple[str, str], int] = {}
    for i, key in enumerate(keys):
        first.setdefault(key, i)
    size = Counter(keys)
    shared: list[Task] = []
    after: list[int | None] = []
    for i, (t, key) in enumerate(zip(tasks, keys, strict=True)):
        if size[key] < 2:
            shared.append(t)
            after.append(None)
            continue
        shared.append(replace(t, frontend_cache=str(out / FRONTEND_DIR / key[0] / key[1])))
        after.append(None if first[key] == i else first[key])
    return shared, after


def _earlier_frontends(out: Path) -> dict[tuple[str, str], str]:
    """``(sequence, config id) -> frontend`` column of the tasks of the batch.json an earlier batch left
    (empty when there is none, or it cannot be read)."""
    try:
        earlier = json.loads((out / "batch.json").read_text())["tasks"]
        return {(t["sequence"], t["config_id"]): t["scores"].get("frontend", "") for t in earlier}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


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
