"""``generate``: render a synthetic world trajectory into a stereo sequence with exact ground truth."""

from __future__ import annotations

import shutil
import uuid
from pathlib import Path

import typer
from rich.table import Table

from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.core.errors import ConfigError, OutputError
from vision_submaps.datasets import open_sequence, write_euroc
from vision_submaps.synthetic.camera import CameraConfig
from vision_submaps.synthetic.generate import list_cases, render_sequence
from vision_submaps.synthetic.scene import RenderConfig
from vision_submaps.synthetic.world_file import load_world

from .app import LazyBar, app, console, handle_errors, print_uncropped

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
    print_uncropped(table)


def _flat_settings(settings: list[str], option: str, cls: str) -> dict[str, object]:
    """``key=value`` strings of one option as a flat mapping (no dotted keys)."""
    data = apply_overrides({}, settings)
    nested = [k for k, v in data.items() if isinstance(v, dict)]
    if nested:
        raise ConfigError(f"{option} takes KEY=VALUE with a {cls} field as KEY, got '{nested[0]}.…'")
    return data


def camera_from_settings(settings: list[str]) -> CameraConfig:
    """The rendered camera from ``key=value`` strings (``CameraConfig`` fields); the default camera without any.

    Raises:
        ConfigError: an unknown key (the known ones are listed) or a value out of range.
    """
    return from_dict(CameraConfig, _flat_settings(settings, "--camera", "CameraConfig"), "camera")


def render_from_settings(settings: list[str], colour: bool = False) -> RenderConfig:
    """The renderer's settings from ``key=value`` strings (``RenderConfig`` fields, e.g. ``noise_sigma_dn=4``).

    Raises:
        ConfigError: an unknown key (the known ones are listed) or a value out of range.
    """
    data = _flat_settings(settings, "--render", "RenderConfig")
    if colour:
        data["colour"] = True
    return from_dict(RenderConfig, data, "render")


def _generate_world(
    world: str,
    trajectory: str | None,
    out: Path,
    frames: int | None,
    seed: int,
    render: RenderConfig,
    workers: int | None,
    overwrite: bool,
    layout: str = "vision_submaps",
    stride: int = 1,
    camera: CameraConfig | None = None,
) -> Path:
    if layout not in _OUT_LAYOUTS:
        raise ConfigError(f"--layout must be one of {', '.join(_OUT_LAYOUTS)}, got {layout!r}")
    if out.exists() and not overwrite:
        raise OutputError(out, "output folder exists (use --overwrite to replace it)")
    w = load_world(world)
    traj = trajectory or w.trajectories[0].name
    w.trajectory(traj)
    # The EuRoC layout is converted from a project-layout render in a hidden sibling folder.
    target = (
        out if layout == "vision_submaps" else out.with_name(f".{out.name}.project-{uuid.uuid4().hex[:8]}")
    )
    with LazyBar(f"{w.name}/{traj}") as progress:
        path = render_sequence(
            world,
            traj,
            target,
            frames=frames,
            seed=seed,
            overwrite=overwrite,
            stride=stride,
            camera=camera,
            render=render,
            workers=workers,
            progress=progress,
        )
    if layout == "vision_submaps":
        return path
    try:
        with LazyBar("EuRoC layout") as conv:
            return write_euroc(open_sequence(path), out, overwrite=overwrite, progress=conv)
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
    stride: int = typer.Option(
        1,
        "--stride",
        min=1,
        help="Keep every N-th frame of the trajectory: the same walk at 1/N of the frame rate (timestamps keep "
        "their true times; --frames counts the frames kept).",
        rich_help_panel=_WORLD_PANEL,
    ),
    seed: int = typer.Option(
        0, "--seed", help="Seed of camera wobble and image noise.", rich_help_panel=_WORLD_PANEL
    ),
    colour: bool = typer.Option(
        False, "--colour", help="Write BGR images instead of 8-bit grey.", rich_help_panel=_WORLD_PANEL
    ),
    camera: list[str] = typer.Option(
        [],
        "--camera",
        help="Set a camera parameter, KEY=VALUE (repeatable): width, height, focal_px, cx_px, cy_px, "
        "baseline_m, rate_hz, height_m (above the floor), tilt_deg (looking down), and the wobble and "
        "smoothing terms of the synthetic_worlds docs. Default: 640x480, focal 400 px, baseline 0.12 m, "
        "20 Hz, 1.2 m high, level.",
        rich_help_panel=_WORLD_PANEL,
    ),
    render: list[str] = typer.Option(
        [],
        "--render",
        help="Set a renderer parameter, KEY=VALUE (repeatable): noise_sigma_dn (image noise, grey levels; "
        "default 1.2), vignetting (0.12), right_gain (0.985), wall_texels_per_m (200), floor_texels_per_m (100), "
        "ceiling_texels_per_m (60).",
        rich_help_panel=_WORLD_PANEL,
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
    look = render_from_settings(render, colour)
    path = _generate_world(
        world,
        trajectory,
        out,
        frames,
        seed,
        look,
        workers,
        overwrite,
        layout,
        stride,
        camera_from_settings(camera),
    )
    console.print(f"wrote {path}")
