"""``generate``: render a synthetic world trajectory into a stereo sequence with exact ground truth."""

from __future__ import annotations

import shutil
import uuid
from pathlib import Path

import typer
from rich.table import Table
from tqdm import tqdm

from ..errors import ConfigError, OutputError
from ..sequence import open_sequence, write_euroc
from ..synthetic.generate import list_cases, render_sequence
from ..synthetic.render import RenderConfig
from ..synthetic.world import load_world
from .app import app, console, handle_errors

_WORLD_PANEL = "Synthetic worlds"
_OUT_LAYOUTS = ("vision_submaps", "euroc")


def _print_cases() -> None:
    table = Table(title="synthetic world cases (sequences/worlds)")
    for col in ("world", "trajectory", "frames", "length", "areas visited", "description"):
        table.add_column(col)
    for c in list_cases():
        table.add_row(
            c.world, c.trajectory, str(c.n_frames), f"{c.length_m:.1f} m", " → ".join(c.areas), c.description
        )
    console.print(table)


def _generate_world(
    world: str,
    trajectory: str | None,
    out: Path,
    frames: int | None,
    seed: int,
    colour: bool,
    workers: int | None,
    overwrite: bool,
    layout: str = "vision_submaps",
) -> Path:
    if layout not in _OUT_LAYOUTS:
        raise ConfigError(f"--layout must be one of {', '.join(_OUT_LAYOUTS)}, got {layout!r}")
    if out.exists() and not overwrite:
        raise OutputError(out, "output folder exists (use --overwrite to replace it)")
    w = load_world(world)
    traj = trajectory or w.trajectories[0].name
    w.trajectory(traj)
    bar = tqdm(total=0, desc=f"{w.name}/{traj}", unit="pair")

    def progress(done: int, total: int) -> None:
        if bar.total != total:
            bar.reset(total=total)
        bar.n = done
        bar.refresh()

    # The EuRoC layout is converted from a project-layout render in a hidden sibling folder.
    target = (
        out if layout == "vision_submaps" else out.with_name(f".{out.name}.project-{uuid.uuid4().hex[:8]}")
    )
    try:
        path = render_sequence(
            world,
            traj,
            target,
            frames=frames,
            seed=seed,
            overwrite=overwrite,
            render=RenderConfig(colour=colour),
            workers=workers,
            progress=progress,
        )
    finally:
        bar.close()
    if layout == "vision_submaps":
        return path
    try:
        with tqdm(total=0, desc="EuRoC layout", unit="pair") as conv:

            def conv_progress(done: int, total: int) -> None:
                if conv.total != total:
                    conv.reset(total=total)
                conv.n = done
                conv.refresh()

            return write_euroc(open_sequence(path), out, overwrite=overwrite, progress=conv_progress)
    finally:
        shutil.rmtree(path, ignore_errors=True)


@app.command("generate")
@handle_errors
def generate(
    world: str = typer.Argument(
        None, help="World name (see --list) or a world YAML file.", show_default=False
    ),
    list_: bool = typer.Option(False, "--list", help="List the shipped world/trajectory cases and exit."),
    trajectory: str = typer.Option(
        None,
        "--trajectory",
        "-t",
        help="Trajectory of the world (default: its first).",
        rich_help_panel=_WORLD_PANEL,
    ),
    out: Path = typer.Option(None, "--out", help="Output sequence folder."),
    layout: str = typer.Option(
        "vision_submaps",
        "--layout",
        help="Output layout: vision_submaps (the project's, ground truth under groundtruth/) or euroc "
        "(mav0/cam0|cam1 + sensor.yaml with body = left camera, poses in "
        "mav0/state_groundtruth_estimate0/data.csv, area annotation OUT/areas.csv for `evaluate --truth`).",
    ),
    frames: int = typer.Option(None, "--frames", min=1, help="Render only the first N frames."),
    seed: int = typer.Option(
        0, "--seed", help="Seed of camera wobble and image noise.", rich_help_panel=_WORLD_PANEL
    ),
    colour: bool = typer.Option(
        False, "--colour", help="Write BGR images instead of 8-bit grey.", rich_help_panel=_WORLD_PANEL
    ),
    workers: int = typer.Option(None, "--workers", min=1, help="Rendering processes (default: up to 2)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the output folder if it exists."),
) -> None:
    """Render a synthetic indoor world along a trajectory: rectified stereo + ground truth (poses, areas,
    transitions, landmarks, depth; with --layout euroc: poses and areas)."""
    if list_:
        _print_cases()
        return
    if world is None:
        raise ConfigError("give a WORLD to render (or --list to see them)")
    if out is None:
        raise ConfigError("--out DIR is required")
    path = _generate_world(world, trajectory, out, frames, seed, colour, workers, overwrite, layout)
    console.print(f"wrote {path}")
