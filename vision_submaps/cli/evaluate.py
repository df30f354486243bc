"""``evaluate``: score results folders against ground truth (area changes, trajectory, landmark partition)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich import box
from rich.table import Table

from vision_submaps.core.errors import ConfigError
from vision_submaps.evaluation.config import EvaluationConfig

from .app import app, console, err_console, handle_errors, print_uncropped


def _fmt(v: Any, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def print_evaluation(rep: dict[str, Any]) -> None:
    """Print one report of :func:`vision_submaps.evaluation.evaluate.evaluate_results`: its warnings (one line each),
    the table of true transitions and the summary."""
    for line in rep.get("warnings", []):
        err_console.print(
            f"[bold yellow]warning:[/] {rep['results']}: {line}", highlight=False, soft_wrap=True
        )
    tr = rep["transitions"]
    # The detector dates the entry into the new area (scored here) before it decides the split, once the
    # evidence has persisted; the decision is the frame where the local map changes in frames.csv and the plots.
    decided = {int(d["entered_frame"]): int(d["decided_frame"]) for d in rep.get("decisions", [])}
    table = Table(
        title=f"area changes of {rep['results']}",
        caption="detected: the frame the entry is dated at (decided: where the local map changed)",
    )
    for col in ("true frame", "from → to", "detected (decided)", "error (frames)", "error (m)"):
        table.add_column(col)
    for e in tr["per_transition"]:
        found = e["detected_frame"]
        table.add_row(
            str(e["true_frame"]),
            f"{e.get('from_area', '')} → {e.get('to_area', '')}",
            "missed" if found is None else f"{found} ({decided.get(int(found), found)})",
            "" if e["error_frames"] is None else str(e["error_frames"]),
            "" if e["error_m"] is None else f"{e['error_m']:+.2f}",
        )
    print_uncropped(table)
    summary = Table(show_header=False)
    summary.add_row("precision / recall / F1", f"{tr['precision']:.2f} / {tr['recall']:.2f} / {tr['f1']:.2f}")
    summary.add_row("false splits (frames)", ", ".join(map(str, tr["false_splits"])) or "none")
    summary.add_row("missed transitions (frames)", ", ".join(map(str, tr["missed"])) or "none")
    if tr.get("median_abs_error_m") is not None:
        summary.add_row("median |error|", f"{tr['median_abs_error_m']:.2f} m")
    part = rep.get("partition")
    if isinstance(part, dict):
        value = (
            f"{part['ari']:.3f} / {part['nmi']:.3f} ({part['n_scored']} landmarks)"
            if part.get("ari") is not None
            else str(part.get("note") or "n/a")
        )
        summary.add_row("landmark partition ARI / NMI", value)
        if part.get("composition"):
            summary.add_row(
                "landmarks per map (true area)",
                "; ".join(
                    f"map {c['local_map']}: " + ", ".join(f"{a} {n}" for a, n in c["areas"].items())
                    for c in part["composition"]
                ),
            )
    traj = rep.get("trajectory")
    if isinstance(traj, dict):
        summary.add_row(
            "trajectory ATE RMSE",
            f"{traj['ate_rmse_m'] * 100:.1f} cm ({traj['ate_percent_of_travel']:.2f} % of {traj['travelled_m']:.1f} m)",
        )
        summary.add_row(
            f"RPE over {traj['rpe_delta_frames']} frames",
            traj["rpe_note"]
            if traj.get("rpe_note")
            else f"{traj['rpe_trans_rmse_m'] * 100:.1f} cm, {traj['rpe_rot_rmse_deg']:.2f}°",
        )
    console.print(summary)


def summary_table(reports: list[dict[str, Any]]) -> Table:
    """One row per results folder: detector, F1, false splits, missed, median |error|, ATE."""
    from vision_submaps.evaluation.evaluate import summary_row

    table = Table(title="summary", box=box.SIMPLE_HEAD, pad_edge=False)
    rows = [summary_row(rep) for rep in reports]
    # Names in full (folded only when they cannot fit); the numeric headers wrap instead.
    for col, key in (("folder", "results"), ("detector", "detector")):
        table.add_column(col, overflow="fold", min_width=min(40, max(len(str(r[key])) for r in rows)))
    for col in ("F1", "false splits", "missed", "median |error| m", "ATE %"):
        table.add_column(col, justify="right", min_width=5)
    for r in rows:
        table.add_row(
            str(r["results"]),
            r["detector"] or "n/a",
            f"{r['f1']:.2f}",
            str(r["false_splits"]),
            str(r["missed"]),
            _fmt(r["median_abs_error_m"], ".2f"),
            _fmt(r["ate_percent_of_travel"], ".2f"),
        )
    return table


@app.command("evaluate")
@handle_errors
def evaluate(
    results: list[Path] = typer.Argument(
        ..., help="Results folder(s) of `run` (several: also a summary and the split consistency)."
    ),
    truth: list[Path] = typer.Option(
        ...,
        "--truth",
        help="Sequence with groundtruth/, a recording with areas.csv, or an annotation CSV "
        "(one per results folder, or one for all).",
    ),
    tolerance_m: float = typer.Option(1.0, "--tolerance-m", help="Match tolerance in metres travelled."),
    tolerance_frames: int = typer.Option(
        None, "--tolerance-frames", help="Match tolerance in frames (instead of metres)."
    ),
) -> None:
    """Score detected area changes (and trajectory, landmark partition) against ground truth."""
    from vision_submaps.core.formats import write_json
    from vision_submaps.evaluation import evaluate_results, read_results, split_consistency
    from vision_submaps.run.plots import plot_with_truth

    if len(truth) not in (1, len(results)):
        raise ConfigError(
            f"give one --truth per results folder, or one for all ({len(truth)} --truth for "
            f"{len(results)} results folders)"
        )
    cfg = EvaluationConfig(tolerance_m=tolerance_m, tolerance_frames=tolerance_frames)
    reports = []
    for k, res in enumerate(results):
        loaded = read_results(res)
        rep = evaluate_results(res, truth[k if len(truth) > 1 else 0], cfg, loaded=loaded)
        write_json(Path(res) / "evaluation.json", rep)
        plot_with_truth(res, loaded, rep)
        print_evaluation(rep)
        console.print(f"written {Path(res) / 'evaluation.json'}")
        reports.append(rep)
    if len(reports) < 2:
        return
    print_uncropped(summary_table(reports))
    cons = split_consistency(reports)
    table = Table(title="where each transition was detected (world frame of the truth)")
    for col in ("transition", "runs detected", "spread (m)"):
        table.add_column(col)
    for key, v in cons.items():
        table.add_row(
            key,
            f"{v['n_detected']}/{len(v['runs'])}",
            "" if v["spread_m"] is None else f"{v['spread_m']:.2f}",
        )
    print_uncropped(table)
    console.print(
        "note: the spread compares where the runs detected each transition; it is only meaningful across runs "
        "of the same trajectory (the same sequence of areas) in one world, whose truths share a world frame",
        highlight=False,
        soft_wrap=True,
    )
    for res in results:
        write_json(Path(res) / "consistency.json", cons)
