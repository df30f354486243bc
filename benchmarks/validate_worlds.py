"""Area detection on worlds of two renderers in one table: the project's own cases, its validation worlds and
worldgen's V1–V6.

``../shared/worldgen`` is a second renderer, not written by this project, with six validation scenarios
(V1–V6: two rooms joined directly, a corridor with a room on each side, one cluttered hall, three rooms in a
row, a 16 m corridor, out and back through one door). This script renders them once (cached in
``--worlds``, with ``--jobs`` processes), renders the project's own cases (the world cache of
``vision-submaps compare``) and its validation worlds (``VALIDATION_WORLDS``, along their first trajectory), runs the pipeline on each, scores every run with ``evaluate`` against the
sequence's truth (worldgen's ``areas.csv``) and prints one table: per case the true transitions, those found,
the false splits, the |error| of the dated entry and of the decision (metres of travel), and F1 at 0.5 m and
1.0 m, with pooled totals per renderer and over all cases.

Use it to validate a change of the area detector, not to tune it: a rule that fixes one scenario and breaks
another is not a fix.

Usage:
    python benchmarks/validate_worlds.py                        # every case (18), the default detector
    python benchmarks/validate_worlds.py --cases V1,V4 --jobs 2
    python benchmarks/validate_worlds.py --workers 2           # two cases at a time (the batch engine)
    python benchmarks/validate_worlds.py --detector paper --set areas.ncut_max=0.25 --markdown

Runs go to ``--out`` (default ``validation_results/``), one folder per case and configuration; a finished run
(its ``run.json`` says ``finished``; the folder name holds a hash of the configuration) is reused with ``--reuse``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vision_submaps.batch.engine import Engine
from vision_submaps.batch.plan import config_id
from vision_submaps.batch.sources import SCENARIOS, default_worlds_dir, worldgen_sequence
from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.core.formats import write_json
from vision_submaps.evaluation import EvaluationConfig, evaluate_results, read_truth, travel_along_truth
from vision_submaps.evaluation.experiments import frontend_key
from vision_submaps.run.pipeline import PipelineConfig
from vision_submaps.run.runner import run_sequence

REPO = Path(__file__).resolve().parents[1]
#: The validation worlds of ``sequences/worlds/validation`` in the table of ``--cases all`` (one per kind of
#: joint: two rooms joined directly, a wide opening, a chain of rooms, double doors, a hall with alcoves, a U).
VALIDATION_WORLDS = ("direct", "wide_opening", "chain", "double_doors", "big_hall_alcoves", "ushape")
TOLERANCES_M = (0.5, 1.0)


@dataclass(frozen=True)
class Case:
    """One sequence of the table: its key, the renderer that drew it and where it is."""

    key: str
    renderer: str  # "project" or "worldgen"
    path: Path


def worldgen_case(key: str, worlds: Path, jobs: int) -> Case:
    """A worldgen scenario, rendered into ``worlds`` unless a complete render is there already."""
    return Case(
        key, "worldgen", worldgen_sequence(key, worlds, jobs, announce=lambda line: print(line, flush=True))
    )


def project_cases() -> list[Case]:
    """The project's own cases (those of ``vision-submaps compare``), rendered into the world cache."""
    from vision_submaps.synthetic.generate import cached_sequence, list_cases

    return [
        Case(f"{c.world}/{c.trajectory}", "project", Path(cached_sequence(c.world, c.trajectory)))
        for c in list_cases()
    ]


def validation_cases(names: list[str]) -> list[Case]:
    """Worlds of ``sequences/worlds/validation`` (each along its first trajectory), rendered into the world cache."""
    from vision_submaps.synthetic.generate import cached_sequence
    from vision_submaps.synthetic.world_file import load_world

    cases = []
    for name in names:
        path = REPO / "sequences" / "worlds" / "validation" / f"{name}.yaml"
        if not path.is_file():
            raise SystemExit(f"no validation world {path}")
        trajectory = load_world(path).trajectories[0].name
        print(f"{name}/{trajectory}: rendering (cached) ...", flush=True)
        cases.append(Case(f"{name}/{trajectory}", "validation", Path(cached_sequence(path, trajectory))))
    return cases


def run_case(case: Case, cfg: PipelineConfig, label: str, out_root: Path, reuse: bool) -> dict[str, Any]:
    """Run the pipeline on one case (or reuse a finished run) and score it at every tolerance."""
    out = out_root / case.key.replace("/", "-") / f"{label}-{config_id(cfg)}"
    run_json = out / "run.json"
    finished = run_json.is_file() and json.loads(run_json.read_text()).get("state") == "finished"
    started = time.perf_counter()
    if not (reuse and finished):
        # The front end depends only on the frames and its own settings: computed once per case and shared by
        # every configuration of the area detector (as ``vision-submaps compare`` does).
        cache = out_root / case.key.replace("/", "-") / f"frontend-{frontend_key(cfg)}"
        run_sequence(case.path, out, cfg, overwrite=True, frontend_cache=cache)
    seconds = time.perf_counter() - started
    reports = {
        tol: evaluate_results(out, case.path, EvaluationConfig(tolerance_m=tol)) for tol in TOLERANCES_M
    }
    write_json(out / "evaluation.json", reports[1.0])
    return score(case, reports, seconds)


def score(case: Case, reports: dict[float, dict[str, Any]], seconds: float) -> dict[str, Any]:
    """One row of the table from the evaluation reports of a run (1.0 m is the headline tolerance)."""
    main = reports[1.0]["transitions"]
    truth = read_truth(case.path)
    travel = travel_along_truth(truth, None)
    decided = {d["entered_frame"]: d["decided_frame"] for d in reports[1.0].get("decisions", [])}
    entry_errors = [abs(t["error_m"]) for t in main["per_transition"] if t.get("detected_frame") is not None]
    decision_errors = []
    for t in main["per_transition"]:
        frame = decided.get(t.get("detected_frame"))
        if frame is not None and travel is not None:
            decision_errors.append(float(travel[frame] - travel[t["true_frame"]]))
    row = {
        "case": case.key,
        "renderer": case.renderer,
        "true": main["n_true"],
        "found": len(entry_errors),
        "detected": main["n_detected"],
        "false": len(main["false_splits"]),
        "entry_error_m": float(np.median(entry_errors)) if entry_errors else math.nan,
        "decision_error_m": max(decision_errors) if decision_errors else math.nan,
        "ate_percent": reports[1.0].get("trajectory", {}).get("ate_percent_of_travel", math.nan),
        "local_maps": reports[1.0].get("n_local_maps"),
        "seconds": seconds,
    }
    for tol in TOLERANCES_M:
        tr = reports[tol]["transitions"]
        row[f"matched@{tol}"] = sum(1 for t in tr["per_transition"] if t.get("detected_frame") is not None)
        row[f"f1@{tol}"] = tr["f1"]
    return row


def pooled(rows: list[dict[str, Any]], label: str) -> dict[str, Any]:
    """Totals of several rows: transitions and splits summed, F1 of the sums, median of the entry errors."""
    out: dict[str, Any] = {"case": label, "renderer": "", "seconds": sum(r["seconds"] for r in rows)}
    for k in ("true", "found", "detected", "false"):
        out[k] = sum(r[k] for r in rows)
    for tol in TOLERANCES_M:
        matched = sum(r[f"matched@{tol}"] for r in rows)
        n_true, n_det = out["true"], out["detected"]
        out[f"matched@{tol}"] = matched
        out[f"f1@{tol}"] = 2 * matched / (n_true + n_det) if n_true + n_det else 1.0
    errs = [r["entry_error_m"] for r in rows if np.isfinite(r["entry_error_m"])]
    out["entry_error_m"] = float(np.median(errs)) if errs else math.nan
    dec = [r["decision_error_m"] for r in rows if np.isfinite(r["decision_error_m"])]
    out["decision_error_m"] = max(dec) if dec else math.nan
    ate = [r["ate_percent"] for r in rows if np.isfinite(r["ate_percent"])]
    out["ate_percent"] = float(np.median(ate)) if ate else math.nan
    out["local_maps"] = ""
    return out


COLUMNS = [
    ("case", "case", "{}"),
    ("true", "true", "{}"),
    ("found", "found (1.0 m)", "{}"),
    ("false", "false splits", "{}"),
    ("entry_error_m", "median |entry error| (m)", "{:.2f}"),
    ("decision_error_m", "latest decision (m after)", "{:.2f}"),
    ("f1@0.5", "F1 @0.5 m", "{:.2f}"),
    ("f1@1.0", "F1 @1.0 m", "{:.2f}"),
    ("ate_percent", "ATE (% of travel)", "{:.2f}"),
    ("local_maps", "local maps", "{}"),
]


def _cell(row: dict[str, Any], key: str, fmt: str) -> str:
    value = row.get(key)
    if value is None or value == "" or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    return fmt.format(value)


def print_table(rows: list[dict[str, Any]], markdown: bool) -> None:
    """The table, as aligned text or as Markdown."""
    header = [title for _, title, _ in COLUMNS]
    body = [[_cell(r, k, f) for k, _, f in COLUMNS] for r in rows]
    if markdown:
        print("| " + " | ".join(header) + " |")
        print("|" + "---|" * len(header))
        for line in body:
            print("| " + " | ".join(line) + " |")
        return
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    for line in body:
        print("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--cases",
        default="all",
        help="comma list of V1..V6, 'worldgen', 'project', 'validation' (the VALIDATION_WORLDS) or 'all'",
    )
    ap.add_argument(
        "--validation",
        default="",
        help="comma list of further worlds of sequences/worlds/validation to add (e.g. lshape,revisit)",
    )
    ap.add_argument("--worlds", type=Path, default=None, help="cache folder of worldgen's renders")
    ap.add_argument("--jobs", type=int, default=2, help="processes for rendering worldgen's scenarios")
    ap.add_argument(
        "--workers",
        type=int,
        default=1,
        help="cases run at once on the batch engine (vision_submaps.batch.engine: a local dask cluster, or a "
        "process pool without dask; 1: one after the other in this process)",
    )
    ap.add_argument(
        "--scheduler", default=None, help="run the cases on this dask scheduler (tcp://HOST:8786)"
    )
    ap.add_argument("--detector", default="default", help="area detector (areas.detector)")
    ap.add_argument("--set", action="append", default=[], dest="overrides", help="KEY=VALUE (repeatable)")
    ap.add_argument("--out", type=Path, default=Path("validation_results"))
    ap.add_argument("--reuse", action="store_true", help="reuse finished runs of the same configuration")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows to this JSON file")
    args = ap.parse_args(argv)

    worlds = args.worlds or default_worlds_dir()
    wanted = [c.strip() for c in args.cases.split(",") if c.strip()]
    keys: list[str] = []
    for w in wanted:
        keys += {"all": ["project", "validation", *SCENARIOS], "worldgen": list(SCENARIOS)}.get(w, [w])
    unknown = [k for k in keys if k not in ("project", "validation") and k not in SCENARIOS]
    if unknown:
        ap.error(
            f"unknown case(s) {', '.join(unknown)}; expected {', '.join(SCENARIOS)}, worldgen, project, "
            "validation, all"
        )
    cases = project_cases() if "project" in keys else []
    cases += [worldgen_case(k, worlds, args.jobs) for k in SCENARIOS if k in keys]
    names = list(VALIDATION_WORLDS) if "validation" in keys else []
    names += [v.strip() for v in args.validation.split(",") if v.strip() and v.strip() not in names]
    cases += validation_cases(names)

    cfg = from_dict(PipelineConfig, apply_overrides({}, [f"areas.detector={args.detector}", *args.overrides]))

    def report(_: int, r: dict[str, Any]) -> None:
        print(
            f"{r['case']}: {r['found']}/{r['true']} found, {r['false']} false, {r['seconds']:.0f} s",
            flush=True,
        )

    with Engine(workers=args.workers, scheduler=args.scheduler, dashboard=False) as engine:
        print(f"{len(cases)} cases on {engine.note}", flush=True)
        rows = engine.map(run_case, cases, args=(cfg, args.detector, args.out, args.reuse), on_result=report)
    table = list(rows)
    for renderer in ("project", "validation", "worldgen"):
        part = [r for r in rows if r["renderer"] == renderer]
        if part and len(part) < len(rows):
            table.append(pooled(part, f"**{renderer}**" if args.markdown else f"[{renderer}]"))
    table.append(pooled(rows, "**all**" if args.markdown else "[all]"))
    print()
    print_table(table, args.markdown)
    if args.json:
        write_json(args.json, {"detector": args.detector, "overrides": args.overrides, "rows": table})
    return 0


if __name__ == "__main__":
    sys.exit(main())
