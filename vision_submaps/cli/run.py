"""``run``, ``evaluate``, ``compare`` and ``demo``: process sequences, score them, compare methods."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

import typer
from rich import box
from rich.table import Table
from tqdm import tqdm

from vision_submaps.areas.registry import detector_names
from vision_submaps.core.config import load_config
from vision_submaps.core.errors import ConfigError
from vision_submaps.run.pipeline import PipelineConfig

from .app import LazyBar, app, console, handle_errors, quiet_dask_logs
from .evaluate import print_evaluation

if TYPE_CHECKING:
    from vision_submaps.run.runner import RunSummary


def _run_with_bar(
    sequence: Path,
    out: Path,
    cfg: PipelineConfig | None,
    overwrite: bool,
    resume: bool,
    max_frames: int | None,
    desc: str = "run",
    rerun: Path | None = None,
    skip_unreadable: bool = False,
) -> RunSummary:
    from vision_submaps.run.runner import run_sequence  # with the plots (matplotlib): on first use

    # In a log file (no terminal) a line every few seconds instead of a redraw per frame.
    bar = tqdm(total=0, desc=desc, unit="frame", mininterval=0.2 if sys.stderr.isatty() else 5.0)

    def progress(done: int, total: int, fps: float) -> None:
        if bar.total != total:
            bar.reset(total=total)
        bar.set_postfix(fps=f"{fps:.1f}", refresh=False)
        bar.update(done - bar.n)

    def terminate(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt  # a kill ends the run like Ctrl-C: results kept, state "interrupted"

    # Replaces the native libraries' handler, which would print a C stack trace and leave the run "running".
    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        return run_sequence(
            sequence,
            out,
            cfg,
            overwrite=overwrite,
            resume=resume,
            max_frames=max_frames,
            progress=progress,
            rerun_path=rerun,
            skip_unreadable=skip_unreadable,
        )
    finally:
        signal.signal(signal.SIGTERM, previous)
        bar.close()


def _print_summary(s: RunSummary) -> None:
    console.print(
        f"{s.state}: {s.n_frames} frames at {s.fps:.1f} frames/s, {s.n_local_maps} local map(s), "
        f"{s.n_area_changes} area change(s) -> {s.out_dir} (plots in {s.out_dir / 'plots'})"
    )


@app.command("run")
@handle_errors
def run(
    sequence: Path = typer.Argument(
        ..., help="Sequence folder (EuRoC/ASL, KITTI odometry or vision_submaps layout)."
    ),
    out: Path = typer.Option(..., "--out", help="Results folder."),
    config: Path = typer.Option(
        None,
        "--config",
        help="YAML file with sections frontend, mapping, areas, run (vision-submaps config --defaults prints them).",
    ),
    set_: list[str] = typer.Option(
        [], "--set", help="Override a setting, e.g. --set areas.detector=paper (repeatable)."
    ),
    detector: str = typer.Option(
        None, "--detector", help="Area detector: default, paper, fixed_size, frame_spectral."
    ),
    max_frames: int = typer.Option(None, "--max-frames", min=1, help="Process at most this many frames."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the results folder if it exists."),
    resume: bool = typer.Option(
        False, "--resume", help="Continue an interrupted run from its last checkpoint."
    ),
    skip_unreadable: bool = typer.Option(
        False, "--skip-unreadable", help="Skip unreadable images with a warning."
    ),
    rerun: Path = typer.Option(
        None, "--rerun", help="Also record the run for the Rerun viewer (FILE.rrd; needs the viewer extra)."
    ),
) -> None:
    """Process a stereo sequence: trajectory, landmark map, local maps and area-change frames."""
    overrides = list(set_)
    if detector:
        choices = detector_names()
        if detector not in choices:
            raise ConfigError(f"unknown --detector {detector!r}; expected one of {', '.join(choices)}")
        overrides.append(f"areas.detector={detector}")
    # On resume the checkpoint's configuration is used; one given as well must be the same (checked).
    cfg = load_config(PipelineConfig, config, overrides) if (config or overrides or not resume) else None
    _print_summary(
        _run_with_bar(
            sequence, out, cfg, overwrite, resume, max_frames, rerun=rerun, skip_unreadable=skip_unreadable
        )
    )


def _summary_table(summary: dict[str, dict[str, object]], title: str) -> Table:
    table = Table(
        title=title,
        caption="|err|: mean over matched transitions; spread: consistency across trajectories (compare.json has more)",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
    )
    for col in ("method", "F1", "|err| m", "|err| fr", "false", "missed", "spread m", "loop"):
        table.add_column(
            col, justify="right" if col != "method" else "left", no_wrap=True, min_width=len(col)
        )

    def f(v: object, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    for method, s in summary.items():
        loop = s["loops_reentered"]
        table.add_row(
            method,
            f(s["f1"], ".2f"),
            f(s["mean_abs_error_m"], ".2f"),
            f(s["mean_abs_error_frames"], ".1f"),
            str(s["false_splits"]),
            str(s["missed"]),
            f(s["consistency_m"], ".2f"),
            "n/a" if loop is None else ("yes" if loop else "no"),
        )
    return table


@app.command("compare")
@handle_errors
def compare_cmd(
    out: Path = typer.Option(Path("compare_results"), "--out", help="Folder for the runs and compare.json."),
    case: list[str] = typer.Option(
        [], "--case", help="WORLD/TRAJECTORY to include (repeatable; default: every shipped case)."
    ),
    method: list[str] = typer.Option(
        [],
        "--method",
        help="Method to include (repeatable; default: default, paper, fixed_size, frame_spectral).",
    ),
    set_: list[str] = typer.Option([], "--set", help="Override a setting for every method (repeatable)."),
    workers: int = typer.Option(
        2, "--workers", min=1, help="Worker processes of the local cluster (1: one run after the other here)."
    ),
    scheduler: str = typer.Option(
        None, "--scheduler", help="Address of a running dask scheduler (tcp://HOST:8786) instead."
    ),
) -> None:
    """Compare the area detectors and the baselines on the synthetic worlds (one table)."""
    from vision_submaps.batch.compare import Job, compare
    from vision_submaps.batch.engine import Engine
    from vision_submaps.evaluation.experiments import METHODS, CaseRun
    from vision_submaps.synthetic.generate import list_cases

    cases = (
        [tuple(c.split("/", 1)) for c in case] if case else [(c.world, c.trajectory) for c in list_cases()]
    )
    for c in cases:
        if len(c) != 2:
            raise typer.BadParameter(f"--case must be WORLD/TRAJECTORY, got {'/'.join(c)}")
    methods = list(method) or list(METHODS)

    def on_run(r: CaseRun) -> None:
        rep = r.report["transitions"]
        console.print(
            f"{r.world}/{r.trajectory} {r.method}: F1 {rep['f1']:.2f}, false splits {len(rep['false_splits'])}"
        )

    engine: Engine[Job, CaseRun] = Engine(workers, scheduler, dashboard=False)
    quiet_dask_logs()
    with engine:
        _, summary = compare([(str(a), str(b)) for a, b in cases], methods, out, engine, set_, on_run)
    console.print(
        _summary_table(summary, f"area-change detection on {len(cases)} synthetic cases (tolerance 1.0 m)")
    )
    console.print(f"written {out / 'compare.json'}")


@app.command("demo")
@handle_errors
def demo(
    out: Path = typer.Option(Path("demo_results"), "--out", help="Results folder of the demo run."),
    world: str = typer.Option(None, "--world", help="Synthetic world (default: office_corridor)."),
    trajectory: str = typer.Option(
        None, "--trajectory", help="Trajectory of the world (default: room_to_corridor)."
    ),
) -> None:
    """Render the default synthetic world (cached), run the pipeline on it, evaluate it and show the plots."""
    from vision_submaps.core.formats import write_json
    from vision_submaps.evaluation import evaluate_results, read_results
    from vision_submaps.evaluation.experiments import DEMO_CASE, method_config
    from vision_submaps.run.plots import plot_with_truth
    from vision_submaps.synthetic.generate import cached_sequence

    w, t = world or DEMO_CASE[0], trajectory or DEMO_CASE[1]
    console.print(f"[bold]1/3[/] synthetic world {w}/{t} (rendered once, then cached)")
    with LazyBar("render") as render_progress:  # a cached world renders nothing and shows no bar
        seq = cached_sequence(w, t, progress=render_progress)
    console.print(f"    sequence: {seq}")
    console.print("[bold]2/3[/] run")
    summary = _run_with_bar(seq, out, method_config("default"), overwrite=True, resume=False, max_frames=None)
    _print_summary(summary)
    console.print("[bold]3/3[/] evaluate against the ground truth")
    loaded = read_results(out)
    rep = evaluate_results(out, seq, loaded=loaded)
    write_json(out / "evaluation.json", rep)
    plot_with_truth(out, loaded, rep)
    print_evaluation(rep)
    console.print(f"plots: {', '.join(str(p) for p in sorted((out / 'plots').glob('*.png')))}")
