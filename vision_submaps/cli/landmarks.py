"""``landmarks``: region landmarks of one stereo pair, written as CSV with an overlay image."""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import typer
from numpy.typing import NDArray

from vision_submaps.core.errors import InputError, OutputError
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.rectification import check_rectified
from vision_submaps.frontend.stereo import FrontendResult, StereoFrontend

from .app import app, console, handle_errors


def _read_grey(path: Path) -> NDArray[np.uint8]:
    if not path.is_file():
        raise InputError(path, "no such file")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError(path, "cannot be read as an image")
    return np.asarray(img, dtype=np.uint8)


def write_landmarks_csv(path: Path, result: FrontendResult, with_points: bool) -> None:
    """One row per landmark: left centre, disparity, ellipse, right centre, quality (and 3-D point with σ)."""
    lm = result.landmarks
    header = [
        "id",
        "x_px",
        "y_px",
        "disparity_px",
        "major_px",
        "minor_px",
        "angle_deg",
        "x_right_px",
        "quality",
    ]
    if with_points:
        header += ["X_m", "Y_m", "Z_m", "sigma_X_m", "sigma_Y_m", "sigma_Z_m"]
    try:
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for i in range(len(lm)):
                row = [i, *lm.center_px[i], lm.disparity_px[i], lm.major_px[i], lm.minor_px[i], lm.angle_deg[i],
                       lm.right_center_px[i, 0], lm.quality[i]]  # fmt: skip
                if with_points:
                    row += [*lm.point_cam_m[i], *np.sqrt(np.diag(lm.point_cov_m2[i]))]
                w.writerow([str(v) if isinstance(v, int) else f"{float(v):.6g}" for v in row])
    except OSError as exc:
        raise OutputError(path, f"cannot be written: {exc}") from exc


def draw_overlay(
    left: NDArray[np.uint8], right: NDArray[np.uint8], result: FrontendResult
) -> NDArray[np.uint8]:
    """Left and right images side by side: all regions in grey, matched ellipses in colour, match lines."""
    h, w = left.shape
    canvas = cv2.cvtColor(np.hstack([left, right]), cv2.COLOR_GRAY2BGR)
    for regions, dx in ((result.regions_left, 0), (result.regions_right, w)):
        axes, ang = regions.axes_px, regions.angle_deg
        for c, a, t in zip(regions.center_px, axes, ang, strict=True):
            cv2.ellipse(canvas, (int(round(c[0] * 16 + dx * 16)), int(round(c[1] * 16))),
                        (int(round(a[0] * 16)), int(round(a[1] * 16))), float(t), 0, 360, (150, 150, 150), 1,
                        cv2.LINE_AA, shift=4)  # fmt: skip
    lm = result.landmarks
    rng = np.random.default_rng(0)
    for i in range(len(lm)):
        colour = tuple(int(v) for v in rng.integers(64, 256, 3))
        size = (int(round(lm.major_px[i] * 16)), int(round(lm.minor_px[i] * 16)))
        for c, dx in ((lm.center_px[i], 0), (lm.right_center_px[i], w)):
            centre = (int(round((c[0] + dx) * 16)), int(round(c[1] * 16)))
            cv2.ellipse(canvas, centre, size, float(lm.angle_deg[i]), 0, 360, colour, 2, cv2.LINE_AA, shift=4)
        p0 = (int(round(lm.center_px[i, 0])), int(round(lm.center_px[i, 1])))
        p1 = (int(round(lm.right_center_px[i, 0] + w)), int(round(lm.right_center_px[i, 1])))
        cv2.line(canvas, p0, p1, colour, 1, cv2.LINE_AA)
    return canvas


@app.command("landmarks")
@handle_errors
def landmarks(
    left: Path = typer.Argument(..., help="Left image (rectified, or raw with --rig of a raw rig)."),
    right: Path = typer.Argument(..., help="Right image, same size."),
    out: Path = typer.Option(..., "--out", help="Output folder for landmarks.csv and overlay.png."),
    rig_path: Path | None = typer.Option(
        None,
        "--rig",
        help="Rig of the images (gives metric 3-D points; a raw rig rectifies the pair first): a rig YAML, a "
        "EuRoC mav0 folder (or the sequence folder holding it), a Kalibr camchain.yaml or a KITTI calib.txt.",
    ),
    min_disparity: float = typer.Option(1.0, "--min-disparity", help="Smallest disparity searched, pixels."),
    max_disparity: float = typer.Option(192.0, "--max-disparity", help="Largest disparity searched, pixels."),
    check: bool = typer.Option(
        True, "--check/--no-check", help="Refuse a pair that is clearly not rectified."
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace existing output files."),
) -> None:
    """Detect, match and triangulate the region landmarks of one stereo pair."""
    from vision_submaps.camera.any_rig import RIG_FORMATS, read_any_rig

    img_l, img_r = _read_grey(left), _read_grey(right)
    size = (img_l.shape[1], img_l.shape[0])
    rig = read_any_rig(rig_path, image_size=size) if rig_path is not None else None
    if rig is not None:
        problem = rig.image_size_problem(*size)
        if problem is not None:
            raise InputError(left, problem)
        if not rig.is_rectified:
            img_l, img_r = rig.rectify_pair(img_l, img_r)
    cfg = replace(StereoConfig(), min_disparity_px=min_disparity, max_disparity_px=max_disparity)
    if check:
        verdict = check_rectified(img_l, img_r, cfg, warn=False)  # refused below, with the reason
        if not verdict.rectified:
            if rig is None:
                hint = f"give the raw rig with --rig (it takes {RIG_FORMATS}), or --no-check to go on"
            elif rig.is_rectified:
                hint = "the rig given with --rig is for rectified images: give the raw rig, or --no-check to go on"
            else:
                hint = "even after rectification with the rig given by --rig: is it the rig of these images? (--no-check goes on)"
            raise InputError(left, f"{verdict.message}; {hint}")
    csv_path, png_path = out / "landmarks.csv", out / "overlay.png"
    if not overwrite:
        for p in (csv_path, png_path):
            if p.exists():
                raise OutputError(p, "exists (use --overwrite)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(out, f"cannot be created: {exc}") from exc
    # One pair: the worker process's start-up (≈ 1.5 s) would cost more than it saves.
    with StereoFrontend(rig, replace(cfg, right_in_process=False)) as frontend:
        result = frontend.process(img_l, img_r)
    write_landmarks_csv(csv_path, result, with_points=rig is not None)
    if not cv2.imwrite(str(png_path), draw_overlay(img_l, img_r, result)):
        raise OutputError(png_path, "cannot be written")
    console.print(
        f"{len(result.regions_left)}/{len(result.regions_right)} regions, {len(result.landmarks)} landmarks "
        f"({result.timings_ms['total']:.0f} ms) -> {csv_path}, {png_path}"
    )
