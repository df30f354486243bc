"""``calibrate`` (stereo rig from board image pairs) and ``generate-boards`` (rendered pairs with known truth)."""

from __future__ import annotations

import logging
from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from vision_submaps.calibration import (
    DISTORTION_MODELS,
    BoardSpec,
    CalibrationConfig,
    CharucoSpec,
    ChessboardSpec,
    StereoCalibrationResult,
    calibrate_from_detections,
    compare_with_plain,
    detect_pairs,
    find_image_pairs,
    load_pairs,
    note_missing_boards,
    write_report,
)
from vision_submaps.camera.opencv_yaml import write_rig
from vision_submaps.core.errors import ConfigError, OutputError

from .app import app, console, err_console, handle_errors, print_uncropped

logger = logging.getLogger(__name__)


def _board(
    board: str,
    cols: int | None,
    rows: int | None,
    square_m: float,
    squares_x: int | None,
    squares_y: int | None,
    marker_m: float | None,
    dictionary: str,
) -> BoardSpec:
    if board == "chessboard":
        if cols is None or rows is None:
            raise ConfigError("--board chessboard needs --cols and --rows (inner corners)")
        return ChessboardSpec(cols, rows, square_m)
    if board == "charuco":
        if squares_x is None or squares_y is None or marker_m is None:
            raise ConfigError("--board charuco needs --squares-x, --squares-y and --marker-m")
        return CharucoSpec(squares_x, squares_y, square_m, marker_m, dictionary)
    raise ConfigError(f"unknown board '{board}' (chessboard or charuco)")


def _fmt(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}f}"


def print_summary(result: StereoCalibrationResult, comparison: dict[str, float] | None = None) -> None:
    """Print the calibration report as rich tables."""
    rig = result.rig
    t = Table(title=f"stereo calibration: {result.board.describe()}, model {result.config.model}")
    t.add_column("quantity")
    t.add_column("left", justify="right")
    t.add_column("right", justify="right")
    # Final (stereo) values; the ± are the per-camera fit's standard deviations.
    for name in ("fx", "fy", "cx", "cy"):
        i = {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}[name]
        t.add_row(
            f"{name} [px]",
            f"{rig.K_left[i]:.3f} ± {result.left.std.get(name, float('nan')):.3f}",
            f"{rig.K_right[i]:.3f} ± {result.right.std.get(name, float('nan')):.3f}",
        )
    t.add_row(
        "distortion",
        " ".join(f"{v:.5f}" for v in rig.dist_left),
        " ".join(f"{v:.5f}" for v in rig.dist_right),
    )
    t.add_row("RMS per camera [px]", _fmt(result.left.rms_px), _fmt(result.right.rms_px))
    t.add_row("views used", str(len(result.left.used_views)), str(len(result.right.used_views)))
    t.add_row(
        "corner coverage (cells / hull)",
        f"{result.coverage_left.cell_fraction:.0%} / {result.coverage_left.hull_fraction:.0%}",
        f"{result.coverage_right.cell_fraction:.0%} / {result.coverage_right.hull_fraction:.0%}",
    )
    print_uncropped(t)
    s = Table(show_header=False, title="stereo")
    s.add_row("stereo RMS", f"{result.stereo_rms_px:.3f} px over {len(result.stereo_views)} views")
    std = result.std_extrinsics
    s.add_row("baseline", f"{rig.baseline_m:.5f} m ± {std.get('baseline_m', float('nan')) * 1000:.3f} mm")
    s.add_row("T (right from left)", " ".join(f"{v:.5f}" for v in rig.t_right_left_m) + " m")
    s.add_row("rectified focal length", f"{rig.focal_px:.2f} px")
    s.add_row(
        "rectified |y_l - y_r|",
        f"median {result.epipolar_median_px:.3f} px, 95 % {result.epipolar_p95_px:.3f} px",
    )
    if comparison and "plain_epipolar_median_px" in comparison:
        s.add_row(
            "plain OpenCV recipe",
            f"stereo RMS {comparison['plain_stereo_rms_px']:.3f} px, |y_l - y_r| median "
            f"{comparison['plain_epipolar_median_px']:.3f} / 95 % {comparison['plain_epipolar_p95_px']:.3f} px "
            f"(ours on the same corners: {comparison['epipolar_median_px']:.3f} / {comparison['epipolar_p95_px']:.3f})",
        )
    print_uncropped(s)
    v = Table(title="per view RMS [px]")
    for col in ("view", "corners L/R", "left", "right", "stereo L/R", "rectified |dy| median"):
        v.add_column(col, justify="right")
    for name, (nl, nr) in result.detections.items():
        st = result.stereo_per_view_rms_px.get(name)
        note = ""
        if (
            name in result.stereo_dropped_views
            or name in result.left.dropped_views
            or name in result.right.dropped_views
        ):
            note = " (dropped)"
        v.add_row(
            name + note,
            f"{nl}/{nr}",
            _fmt(result.left.per_view_rms_px[name]) if name in result.left.per_view_rms_px else "-",
            _fmt(result.right.per_view_rms_px[name]) if name in result.right.per_view_rms_px else "-",
            f"{st[0]:.3f}/{st[1]:.3f}" if st else "-",
            _fmt(result.epipolar_per_view_px[name]) if name in result.epipolar_per_view_px else "-",
        )
    print_uncropped(v)
    for w in result.warnings:
        err_console.print(f"[bold yellow]warning:[/] {w}", highlight=False, soft_wrap=True)


@app.command("calibrate")
@handle_errors
def calibrate(
    images: Path = typer.Argument(
        ...,
        help="Folder of board pairs: left01.jpg/right01.jpg, 01_left/01_right, or left/ and right/ subfolders.",
    ),
    out: Path = typer.Option(
        ..., "--out", help="Rig file to write (OpenCV FileStorage YAML, see calib/README.md)."
    ),
    board: str = typer.Option("chessboard", "--board", help="Target: chessboard or charuco."),
    cols: int | None = typer.Option(None, "--cols", help="Chessboard: inner corners per row."),
    rows: int | None = typer.Option(None, "--rows", help="Chessboard: inner corners per column."),
    square_m: float = typer.Option(
        ..., "--square-m", help="Side of one square, metres (sets the baseline's scale)."
    ),
    squares_x: int | None = typer.Option(None, "--squares-x", help="ChArUco: squares along x."),
    squares_y: int | None = typer.Option(None, "--squares-y", help="ChArUco: squares along y."),
    marker_m: float | None = typer.Option(None, "--marker-m", help="ChArUco: marker side, metres."),
    dictionary: str = typer.Option("DICT_5X5_100", "--dictionary", help="ChArUco: ArUco dictionary name."),
    model: str = typer.Option(
        "radtan5", "--model", help=f"Distortion model: {', '.join(DISTORTION_MODELS)}."
    ),
    detector: str = typer.Option("classic", "--detector", help="Chessboard detector: classic or sb."),
    stereo_mode: str = typer.Option(
        "guess", "--stereo-mode", help="Stereo step: guess (refine intrinsics jointly) or fix (keep them)."
    ),
    report: Path | None = typer.Option(
        None, "--report", help="Report folder (default: <out stem>_report next to it)."
    ),
    compare_opencv: bool = typer.Option(
        False, "--compare-opencv", help="Also run the plain OpenCV recipe and compare (chessboard only)."
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing rig file."),
) -> None:
    """Calibrate a stereo rig from chessboard or ChArUco image pairs and write the rig file and a report."""
    spec = _board(board, cols, rows, square_m, squares_x, squares_y, marker_m, dictionary)
    config = CalibrationConfig(model=model, detector=detector, stereo_mode=stereo_mode)  # type: ignore[arg-type]
    if out.exists() and not overwrite:
        raise OutputError(out, "exists (use --overwrite)")
    pairs = find_image_pairs(images)
    imgs, size = load_pairs(pairs)
    with Progress(
        TextColumn("detecting board"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
    ) as progress:
        task = progress.add_task("detect", total=len(pairs))
        dets_l, dets_r = detect_pairs(pairs, imgs, spec, config, on_pair=lambda _k: progress.advance(task))
    names = [p.name for p in pairs]
    result = calibrate_from_detections(names, dets_l, dets_r, size, spec, config, source=str(images))
    result = note_missing_boards(result, pairs, dets_l, dets_r)
    comparison = compare_with_plain(result, imgs, dets_l, dets_r, names) if compare_opencv else None
    write_rig(out, result.rig)
    report_dir = report if report is not None else out.with_name(out.stem + "_report")
    files = write_report(result, report_dir, comparison)
    print_summary(result, comparison)
    console.print(f"rig written to [bold]{out}[/], report in [bold]{report_dir}[/] ({len(files)} files)")


@app.command("generate-boards")
@handle_errors
def generate_boards(
    out: Path = typer.Option(..., "--out", help="Output folder for leftNN.png/rightNN.png and truth.yaml."),
    board: str = typer.Option(
        "chessboard", "--board", help="Target: chessboard (9x6, 30 mm) or charuco (11x8, 30 mm)."
    ),
    pairs: int = typer.Option(20, "--pairs", help="Number of stereo pairs (24 for ChArUco, see docs)."),
    seed: int = typer.Option(0, "--seed", help="Random seed."),
    width: int = typer.Option(640, "--width", help="Image width, pixels."),
    height: int = typer.Option(480, "--height", help="Image height, pixels."),
    overwrite: bool = typer.Option(
        False, "--overwrite", help="Write into a folder that already holds boards."
    ),
) -> None:
    """Render calibration board pairs seen by a known raw stereo rig (exact ground truth in truth.yaml)."""
    from vision_submaps.synthetic.boards import (
        BoardRenderConfig,
        board_test_rig,
        render_board_set,
        write_board_set,
    )

    if board == "chessboard":
        spec: BoardSpec = ChessboardSpec(9, 6, 0.03)
        cfg = BoardRenderConfig(n_pairs=pairs, seed=seed)
    elif board == "charuco":
        # 40 % of the views run off an image edge or corner (ChArUco corners are identified one by one); the
        # board fills at least 45 % of the image width so that its markers stay decodable.
        spec = CharucoSpec(11, 8, 0.03, 0.022, "DICT_5X5_100")
        cfg = BoardRenderConfig(
            n_pairs=pairs, seed=seed, partial_fraction=0.4, min_width_fraction=0.45, max_width_fraction=0.95
        )
    else:
        raise ConfigError(f"unknown board '{board}' (chessboard or charuco)")
    rig = board_test_rig(width, height)
    with console.status(f"rendering {pairs} pairs of a {spec.describe()}"):
        board_set = render_board_set(spec, rig, cfg)
    files = write_board_set(board_set, out, overwrite=overwrite)
    console.print(f"wrote {len(files)} files to [bold]{out}[/] ({spec.describe()})")
    if isinstance(spec, ChessboardSpec):
        console.print(
            f"calibrate with: vision-submaps calibrate {out} --board chessboard --cols {spec.cols} "
            f"--rows {spec.rows} --square-m {spec.square_m} --out rig.yaml"
        )
    else:
        console.print(
            f"calibrate with: vision-submaps calibrate {out} --board charuco --squares-x {spec.squares_x} "
            f"--squares-y {spec.squares_y} --square-m {spec.square_m} --marker-m {spec.marker_m} "
            f"--dictionary {spec.dictionary} --out rig.yaml"
        )
