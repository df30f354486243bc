"""``info``, ``rectify`` and ``import-pairs``: look at a stereo sequence, write a rectified copy, make one from image folders."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.table import Table
from tqdm import tqdm

from vision_submaps.core.errors import InputError
from vision_submaps.core.formats import read_image, write_tum
from vision_submaps.core.geometry import se3_inverse
from vision_submaps.datasets import SequenceWriter, open_sequence

from .app import LazyBar, app, console, err_console, handle_errors, print_uncropped


@app.command("info")
@handle_errors
def info(
    path: Path = typer.Argument(
        ..., help="Sequence folder (EuRoC/ASL, KITTI odometry or vision_submaps layout)."
    ),
) -> None:
    """Describe a stereo sequence: layout, pairs, resolution (of the first pair on disk; a warning when it is not
    the rig's), rate, rig and ground truth."""
    seq = open_sequence(path)
    rig = seq.rig
    table = Table(title=f"{seq.name} ({seq.path})", show_header=False)
    table.add_row("layout", seq.layout)
    table.add_row("stereo pairs", str(len(seq)))
    # The size of the images on disk (one pair only, to stay fast), checked against the rig's.
    warnings: list[str] = []
    first = seq.frames[0]
    try:
        left, right = read_image(first.left_path), read_image(first.right_path)
    except InputError as exc:
        table.add_row("resolution", "unknown (first pair unreadable)")
        table.add_row("rig calibrated for", f"{rig.image_size[0]}x{rig.image_size[1]}")
        warnings.append(f"the first pair cannot be read: {exc}")
    else:
        width, height = left.shape[1], left.shape[0]
        table.add_row("resolution", f"{width}x{height}")
        if right.shape != left.shape:
            warnings.append(
                f"{first.right_path}: image is {right.shape[1]}x{right.shape[0]} but the left one is {width}x{height}"
            )
        problem = rig.image_size_problem(width, height)
        if problem is not None:
            table.add_row("rig calibrated for", f"{rig.image_size[0]}x{rig.image_size[1]}")
            warnings.append(f"{problem}: run and rectify will fail on this sequence")
    rate = seq.rate_hz
    table.add_row("rate", "n/a" if math.isnan(rate) else f"{rate:.2f} Hz")
    t0, t1 = seq.frames[0].timestamp_s, seq.frames[-1].timestamp_s
    table.add_row("duration", f"{t1 - t0:.3f} s")
    table.add_row(
        "rig", "rectified input" if rig.is_rectified else f"raw (rectified on the fly), {rig.source}"
    )
    if not rig.is_rectified:
        fisheye = rig.distortion_model == "equidistant"
        table.add_row("lens model", "equidistant (fisheye)" if fisheye else "radial-tangential")
    table.add_row("rectified baseline", f"{rig.baseline_m:.4f} m")
    table.add_row("rectified focal length", f"{rig.focal_px:.2f} px")
    table.add_row("rectified principal point", f"({rig.cx_px:.2f}, {rig.cy_px:.2f}) px")
    gt = seq.groundtruth
    table.add_row("ground truth", f"found: {len(gt.timestamps_s)} poses ({gt.source})" if gt else "not found")
    for note in seq.skipped:
        table.add_row("note", note)
    print_uncropped(table)
    for warning in warnings:
        err_console.print(f"[bold yellow]warning:[/] {warning}", highlight=False, soft_wrap=True)


@app.command("rectify")
@handle_errors
def rectify(
    path: Path = typer.Argument(..., help="Input sequence folder."),
    out: Path = typer.Option(..., "--out", help="Output folder (project layout)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the output folder if it exists."),
    skip_unreadable: bool = typer.Option(
        False, "--skip-unreadable", help="Skip unreadable images with a warning."
    ),
) -> None:
    """Write a rectified copy of a sequence in the project's layout, with its rectified rig file."""
    seq = open_sequence(path, skip_unreadable=skip_unreadable)
    rect_rig = seq.rectified_rig
    writer = SequenceWriter(
        out,
        rect_rig,
        name=f"{seq.name}-rectified",
        rate_hz=seq.rate_hz,
        overwrite=overwrite,
        extra_meta={"source": str(seq.path.resolve()), "source_layout": seq.layout},
    )
    for frame in tqdm(seq, total=len(seq), desc="rectify", unit="pair"):
        writer.add(frame.timestamp_s, frame.left, frame.right)
    if seq.groundtruth is not None:
        # Ground truth is for the raw left camera; the rectified camera is rotated by R1 relative to it.
        T_cam_rect = se3_inverse(seq.rig.T_rectleft_left)
        gt = seq.groundtruth
        (writer.root / "groundtruth").mkdir()
        write_tum(
            writer.root / "groundtruth" / "poses.tum",
            gt.timestamps_s,
            (T @ T_cam_rect for T in gt.T_world_cam),
        )
    out_dir = writer.close()
    console.print(
        f"wrote {len(writer.rows)} rectified pairs to {out_dir} "
        f"(baseline {rect_rig.baseline_m:.4f} m, f {rect_rig.focal_px:.2f} px)"
    )


@app.command("import-pairs")
@handle_errors
def import_pairs(
    left: Path = typer.Argument(..., help="Folder of left images."),
    right: Path = typer.Argument(
        ..., help="Folder of right images (paired with the left ones in name order)."
    ),
    rig: Path = typer.Option(
        ..., "--rig", help="The rig of these images (e.g. the RIG.yaml of `calibrate`; any rig format)."
    ),
    out: Path = typer.Option(..., "--out", help="Sequence folder to write (project layout)."),
    rate_hz: float = typer.Option(20.0, "--rate", help="Frame rate, Hz (frame k is at k / rate seconds)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the output folder if it exists."),
) -> None:
    """Make a sequence from two folders of images and a rig file, ready for `info`, `rectify` and `run`."""
    from vision_submaps.datasets.project import import_image_folders

    with LazyBar("import") as progress:
        out_dir = import_image_folders(left, right, rig, out, rate_hz, overwrite, progress)
    seq = open_sequence(out_dir)
    console.print(
        f"wrote {len(seq)} pairs to {out_dir} ({'rectified' if seq.rig.is_rectified else 'raw, rectified by run'}; "
        f"rectified baseline {seq.rectified_rig.baseline_m:.4f} m, f {seq.rectified_rig.focal_px:.2f} px)"
    )
