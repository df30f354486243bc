"""``batch``: a plan of sequences × configurations, each one ``run`` + ``evaluate``, on dask or locally."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich import box
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from vision_submaps.batch.engine import Engine
from vision_submaps.batch.plan import Task, load_plan

from .app import app, console, err_console, handle_errors, print_uncropped, quiet_dask_logs

if TYPE_CHECKING:
    from vision_submaps.batch.tasks import TaskResult


def batch_table(rows: list[dict[str, Any]], title: str) -> Table:
    """The summary table as printed: the columns of ``summary.csv`` but the errors (printed below it)."""
    from vision_submaps.batch.summary import COLUMNS, TOTAL, cell

    table = Table(
        title=title,
        caption="true: transitions; det.: detected; found, false: at 1.0 m; |err|: median over those found (m); "
        "ATE: % of travel; fps: frames/s (of the later stages only where the front end is shared: read from "
        "the sequence's first task)",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
    )
    # The state only when some task did not simply finish (failed, or resumed from an earlier batch).
    plain = all(r["state"] == "finished" for r in rows if r["sequence"] != TOTAL)
    shared = any(r.get("frontend") for r in rows)
    columns = [
        c
        for c in COLUMNS
        if c[0] != "error" and not (plain and c[0] == "state") and (shared or c[0] != "frontend")
    ]
    for key, header, _ in columns:
        if key in ("sequence", "config", "state"):
            table.add_column(header, overflow="fold", min_width=min(16, max(len(str(r[key])) for r in rows)))
        else:
            table.add_column(header, justify="right", no_wrap=True, min_width=len(header))
    for r in rows:
        total = r["sequence"] == TOTAL
        style = "bold" if total else ("red" if r["state"] == "failed" else None)
        table.add_row(*(cell(r, k, f) for k, _, f in columns), style=style, end_section=total)
    return table


@app.command("batch")
@handle_errors
def batch(
    plan: Path = typer.Argument(..., help="Plan file (YAML): sequences, detectors, --set grid or list."),
    out: Path = typer.Option(..., "--out", help="Output folder: DIR/<sequence>/<config-id>/ per task."),
    workers: int = typer.Option(
        2,
        "--workers",
        min=1,
        help="Worker processes of the local cluster (1: the tasks one after the other here).",
    ),
    scheduler: str = typer.Option(
        None, "--scheduler", help="Address of a running dask scheduler (tcp://HOST:8786) instead."
    ),
    resume: bool = typer.Option(
        False, "--resume", help="Skip the runs of finished tasks (run.json says finished); run the rest."
    ),
    shared_frontend: bool = typer.Option(
        True,
        "--shared-frontend/--no-shared-frontend",
        help="Compute each sequence's front end once for all its configurations of one front end "
        "(DIR/.frontend/), or once per task.",
    ),
) -> None:
    """Run and evaluate every sequence of a plan with every configuration; one summary table."""
    from vision_submaps.batch.batch import run_batch

    loaded = load_plan(plan)
    tasks = loaded.tasks(announce=lambda line: console.print(line, highlight=False), jobs=workers)
    n_seq, n_cfg = len(loaded.sequences), len(loaded.configs)
    engine: Engine[Task, TaskResult] = Engine(workers, scheduler)  # one worker: in this process
    quiet_dask_logs()
    with engine:
        console.print(
            f"{len(tasks)} task(s): {n_seq} sequence(s) × {n_cfg} configuration(s) on {engine.note}"
        )
        if engine.dashboard_link:
            console.print(f"dashboard: {engine.dashboard_link}", highlight=False)
        with Progress(
            TextColumn("batch"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.description}"),
            console=err_console,
            transient=False,
        ) as progress:
            bar = progress.add_task("", total=len(tasks))

            def on_result(task: Task, result: TaskResult) -> None:
                note = f"{task.key}: {result.state}" + (f" ({result.error})" if result.error else "")
                progress.update(bar, advance=1, description=note)

            result = run_batch(
                tasks, out, engine, resume=resume, on_result=on_result, share_frontend=shared_frontend
            )
    print_uncropped(batch_table(result.rows, f"{plan.name}: {len(tasks)} task(s), tolerances 0.5 and 1.0 m"))
    for r in result.failed:
        err_console.print(f"[bold red]failed:[/] {r.sequence}/{r.config_id}: {r.error}", highlight=False)
    console.print(f"written {out / 'summary.csv'} and {out / 'batch.json'}")
    if result.failed:
        raise typer.Exit(1)
