"""``generate``: render a synthetic world trajectory into a stereo sequence with exact ground truth."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table
from tqdm import tqdm

from ..errors import ConfigError
from ..synthetic.generate import list_cases, render_sequence
from ..synthetic.render import RenderConfig
from ..synthetic.world import load_world
from .app import app, console, handle_errors

_WORLD_PANEL = "Synthetic worlds"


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
) -> Path:
    w = load_world(world)
    traj = trajectory or w.trajectories[0].name
    w.trajectory(traj)
    bar = tqdm(total=0, desc=f"{w.name}/{traj}", unit="pair")

    def progress(done: int, total: int) -> None:
        if bar.total != total:
            bar.reset(total=total)
        bar.n = done
        bar.refresh()

    try:
        return render_sequence(
            world,
            traj,
            out,
            frames=frames,
            seed=seed,
            overwrite=overwrite,
            render=RenderConfig(colour=colour),
            workers=workers,
            progress=progress,
        )
    finally:
        bar.close()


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
    out: Path = typer.Option(None, "--out", help="Output sequence folder (project layout)."),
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
    transitions, landmarks, depth)."""
    if list_:
        _print_cases()
        return
    if world is None:
        raise ConfigError("give a WORLD to render (or --list to see them)")
    if out is None:
        raise ConfigError("--out DIR is required")
    path = _generate_world(world, trajectory, out, frames, seed, colour, workers, overwrite)
    console.print(f"wrote {path}")
