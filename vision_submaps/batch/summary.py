"""The table of a batch: one row per sequence × configuration, plus each configuration's totals.

Rows are grouped by configuration, the configurations sorted by their pooled F1 at 1.0 m (best first);
each group ends with its totals: transitions, found and false splits summed, F1 of the sums at each
tolerance, the median of every |error| of the group, the median ATE and the frames/s over all its frames.
A failed task is a row with its error and no scores. ``frontend`` says ``shared`` for a task whose run read
its front end from another task's (:mod:`~vision_submaps.batch.batch`): its frames/s count the later stages
only (``batch --no-shared-frontend`` times every task whole). ``DIR/summary.csv`` holds the table as
printed.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .plan import Task
from .tasks import TOLERANCES_M, TaskResult

TOTAL = "(all)"

#: The columns of ``summary.csv`` (key, header of the printed table, number format).
COLUMNS = (
    ("sequence", "sequence", "{}"),
    ("config", "configuration", "{}"),
    ("state", "state", "{}"),
    ("transitions", "true", "{}"),
    ("detected", "det.", "{}"),
    ("found", "found", "{}"),
    ("false", "false", "{}"),
    ("f1@0.5", "F1 .5m", "{:.2f}"),
    ("f1@1.0", "F1 1m", "{:.2f}"),
    ("median_abs_error_m", "|err|m", "{:.2f}"),
    ("ate_percent", "ATE%", "{:.2f}"),
    ("fps", "fps", "{:.1f}"),
    ("frontend", "front end", "{}"),
    ("error", "error", "{}"),
)


def summary_rows(tasks: list[Task], results: list[TaskResult]) -> list[dict[str, Any]]:
    """The table (see the module docstring) from the tasks and their results (in the same order)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for task, res in zip(tasks, results, strict=True):
        row = {"sequence": task.sequence, "config": task.config_id, "state": res.state, "error": res.error}
        row.update(res.scores)
        groups.setdefault(task.config_id, []).append(row)
    totals = {c: pooled(rows, c) for c, rows in groups.items()}
    order = sorted(groups, key=lambda c: -_number(totals[c].get("f1@1.0"), -1.0))
    out: list[dict[str, Any]] = []
    for c in order:
        out += [*groups[c], totals[c]]
    return out


def pooled(rows: list[dict[str, Any]], config: str) -> dict[str, Any]:
    """The totals of one configuration's rows (failed tasks count in ``state`` only)."""
    done = [r for r in rows if r["state"] != "failed"]
    failed = len(rows) - len(done)
    out: dict[str, Any] = {
        "sequence": TOTAL,
        "config": config,
        "state": f"{len(done)} done" + (f", {failed} failed" if failed else ""),
        "error": "",
    }
    detected = [r["detected"] for r in done if r.get("detected") is not None]
    out["detected"] = sum(detected) if detected else None
    scored = [r for r in done if "transitions" in r]
    if scored:
        for k in ("transitions", "detected", "found", "false"):
            out[k] = sum(r[k] for r in scored)
        for tol in TOLERANCES_M:
            matched = sum(r[f"matched@{tol}"] for r in scored)
            n = out["transitions"] + out["detected"]
            out[f"f1@{tol}"] = 2 * matched / n if n else 1.0
        errors = [e for r in scored for e in r["abs_errors_m"]]
        out["median_abs_error_m"] = float(np.median(errors)) if errors else None
        ate = [r["ate_percent"] for r in scored if _finite(r.get("ate_percent"))]
        out["ate_percent"] = float(np.median(ate)) if ate else None
    frames = sum(r.get("frames") or 0 for r in done)
    seconds = sum(r.get("run_seconds") or 0.0 for r in done)
    out["fps"] = frames / seconds if seconds > 0 else None
    return out


def cell(row: dict[str, Any], key: str, fmt: str) -> str:
    """A cell of the table: the formatted value, or empty when there is none."""
    value = row.get(key)
    if value is None or value == "" or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return fmt.format(value)


def summary_csv(rows: list[dict[str, Any]]) -> str:
    """``summary.csv``: the table's columns, its cells as printed."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([k for k, _, _ in COLUMNS])
    for r in rows:
        writer.writerow([cell(r, k, f) for k, _, f in COLUMNS])
    return buf.getvalue()


def write_summary(out_root: str | Path, rows: list[dict[str, Any]]) -> Path:
    """Write ``DIR/summary.csv`` (atomically)."""
    path = Path(out_root) / "summary.csv"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(summary_csv(rows))
    tmp.replace(path)
    return path


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _number(v: Any, default: float) -> float:
    return float(v) if _finite(v) else default
