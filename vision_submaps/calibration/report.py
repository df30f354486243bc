"""The calibration report: ``report.json``, the coverage and per-view RMS figures, and the plain-OpenCV reference.

:func:`report_dict` is the JSON content and :func:`write_report` writes it with two PNG figures.
:func:`compare_with_plain` runs the textbook OpenCV recipe (:func:`plain_opencv_calibration`) on the same images
and measures both rigs on the same corners, for the report's ``plain_opencv_comparison`` section.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration.boards import (
    BoardDetection,
    ChessboardSpec,
    common_corners,
    match_chessboard_labelling,
)
from vision_submaps.calibration.quality import rectified_epipolar_errors
from vision_submaps.calibration.types import CameraCalibration, Coverage, StereoCalibrationResult
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import CalibrationError

# ---------------------------------------------------------------------------------------------- plain recipe


def plain_opencv_calibration(
    images: Sequence[tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    board: ChessboardSpec,
    image_size: tuple[int, int],
) -> tuple[StereoRig | None, float, int]:
    """The textbook OpenCV recipe, kept as the reference that the report compares against.

    ``findChessboardCorners`` + ``cornerSubPix`` (11x11 window), ``calibrateCamera`` for each camera with
    default flags, then ``stereoCalibrate`` with ``CALIB_FIX_INTRINSIC``; pairs where either image fails are
    skipped; no outlier handling.

    Returns:
        ``(rig, stereo RMS in pixels, number of pairs used)``; ``(None, nan, n)`` when fewer than 3 pairs were
        detected or the rig is degenerate.
    """
    obj_pts = board.object_points().astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    objs, pl, pr = [], [], []
    for left, right in images:
        found = []
        for img in (left, right):
            ok, c = cv2.findChessboardCorners(img, (board.cols, board.rows))
            if not ok:
                break
            c = cv2.cornerSubPix(img, np.asarray(c, np.float32).reshape(-1, 1, 2), (11, 11), (-1, -1), crit)
            found.append(np.asarray(c, np.float32).reshape(-1, 2))
        if len(found) == 2:
            objs.append(obj_pts)
            pl.append(found[0])
            pr.append(found[1])
    if len(objs) < 3:
        return None, math.nan, len(objs)
    _, K1, D1, _, _ = cv2.calibrateCamera(objs, pl, image_size, None, None)
    _, K2, D2, _, _ = cv2.calibrateCamera(objs, pr, image_size, None, None)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(
        objs, pl, pr, K1, D1, K2, D2, image_size, flags=cv2.CALIB_FIX_INTRINSIC
    )
    try:
        rig = StereoRig(
            K1, np.ravel(D1), K2, np.ravel(D2), R, np.ravel(T), image_size, source="plain OpenCV recipe"
        )
        _ = rig.rectification
    except CalibrationError:
        return None, float(rms), len(objs)
    return rig, float(rms), len(objs)


def compare_with_plain(
    result: StereoCalibrationResult,
    images: Sequence[tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    dets_left: Sequence[BoardDetection | None],
    dets_right: Sequence[BoardDetection | None],
    names: Sequence[str],
) -> dict[str, float]:
    """Run :func:`plain_opencv_calibration` on the same images and measure both rigs on the same corners.

    The rectified epipolar error of both rigs is evaluated on this calibration's stereo-view corners (the same
    points for both), so the figures compare the rigs, not the detectors.

    Returns:
        ``plain_stereo_rms_px``, ``plain_pairs``, ``plain_epipolar_median_px``, ``plain_epipolar_p95_px``,
        ``epipolar_median_px``, ``epipolar_p95_px`` (ours on the same points); empty for ChArUco boards.
    """
    if not isinstance(result.board, ChessboardSpec):
        return {}
    rig, rms, n = plain_opencv_calibration(images, result.board, result.image_size)
    out: dict[str, float] = {"plain_stereo_rms_px": rms, "plain_pairs": float(n)}
    idx = {nm: i for i, nm in enumerate(names)}
    pl, pr = [], []
    for nm in result.stereo_views:
        dl, dr = dets_left[idx[nm]], dets_right[idx[nm]]
        if dl is not None and dr is not None:
            _, a, b = common_corners(dl, match_chessboard_labelling(dl, dr))
            pl.append(a)
            pr.append(b)
    if rig is None or not pl:
        return out
    ours = rectified_epipolar_errors(result.rig, np.vstack(pl), np.vstack(pr))
    plain = rectified_epipolar_errors(rig, np.vstack(pl), np.vstack(pr))
    out.update(
        plain_epipolar_median_px=float(np.median(plain)),
        plain_epipolar_p95_px=float(np.percentile(plain, 95)),
        epipolar_median_px=float(np.median(ours)),
        epipolar_p95_px=float(np.percentile(ours, 95)),
    )
    return out


# ---------------------------------------------------------------------------------------------- report


def report_dict(
    result: StereoCalibrationResult, comparison: dict[str, float] | None = None
) -> dict[str, Any]:
    """The report as plain JSON-serialisable data (what ``report.json`` holds)."""
    rig = result.rig

    def cam(c: CameraCalibration) -> dict[str, Any]:
        return {
            "K": c.K.tolist(),
            "dist": c.dist.tolist(),
            "rms_px": c.rms_px,
            "per_view_rms_px": c.per_view_rms_px,
            "dropped_views": c.dropped_views,
            "std": c.std,
            "n_corners": c.n_corners,
        }

    def cov(c: Coverage) -> dict[str, Any]:
        return {
            "cell_fraction": c.cell_fraction,
            "hull_fraction": c.hull_fraction,
            "counts": c.counts.tolist(),
        }

    out: dict[str, Any] = {
        "board": {"kind": result.board.kind, "description": result.board.describe()},
        "config": {
            "model": result.config.model,
            "detector": result.config.detector,
            "refine": result.config.refine,
            "stereo_mode": result.config.stereo_mode,
            "outlier_factor": result.config.outlier_factor,
            "outlier_min_px": result.config.outlier_min_px,
        },
        "image_size": list(result.image_size),
        "detections": {k: list(v) for k, v in result.detections.items()},
        "left": cam(result.left),
        "right": cam(result.right),
        "stereo": {
            "rms_px": result.stereo_rms_px,
            "views": list(result.stereo_views),
            "per_view_rms_px": {k: list(v) for k, v in result.stereo_per_view_rms_px.items()},
            "dropped_views": result.stereo_dropped_views,
            "R": rig.R_right_left.tolist(),
            "T_m": rig.t_right_left_m.tolist(),
            "std_extrinsics": result.std_extrinsics,
        },
        "rectified": {
            "focal_px": rig.focal_px,
            "baseline_m": rig.baseline_m,
            "cx_px": rig.cx_px,
            "cy_px": rig.cy_px,
            "epipolar_median_px": result.epipolar_median_px,
            "epipolar_p95_px": result.epipolar_p95_px,
            "epipolar_per_view_px": result.epipolar_per_view_px,
        },
        "coverage": {
            "grid": list(result.config.coverage_grid),
            "left": cov(result.coverage_left),
            "right": cov(result.coverage_right),
        },
        "warnings": list(result.warnings),
    }
    if comparison:
        out["plain_opencv_comparison"] = comparison
    return out


def write_report(
    result: StereoCalibrationResult,
    out_dir: str | Path,
    comparison: dict[str, float] | None = None,
) -> list[Path]:
    """Write ``report.json``, ``coverage.png`` (corner heat map) and ``per_view_rms.png`` into ``out_dir``.

    Returns:
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    path = out / "report.json"
    path.write_text(json.dumps(report_dict(result, comparison), indent=2))
    written.append(path)
    written.append(_plot_coverage(result, out / "coverage.png"))
    written.append(_plot_per_view_rms(result, out / "per_view_rms.png"))
    return written


def _plot_coverage(result: StereoCalibrationResult, path: Path) -> Path:
    """Heat map of the corners of each camera's fit over its image, with the coverage check's grid."""
    import matplotlib.pyplot as plt

    w, h = result.image_size
    gx, gy = result.config.coverage_grid
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, side, pts, cov in (
        (axes[0], "left", result.corners_left, result.coverage_left),
        (axes[1], "right", result.corners_right, result.coverage_right),
    ):
        bins = (max(gx * 4, 8), max(gy * 4, 6))
        hist, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=bins, range=[[-0.5, w - 0.5], [-0.5, h - 0.5]])
        im = ax.imshow(hist.T, extent=(-0.5, w - 0.5, h - 0.5, -0.5), cmap="magma", interpolation="nearest")
        for i in range(1, gx):
            ax.axvline(i * w / gx - 0.5, color="cyan", lw=0.5, alpha=0.6)
        for j in range(1, gy):
            ax.axhline(j * h / gy - 0.5, color="cyan", lw=0.5, alpha=0.6)
        ax.set_title(f"{side}: cells {cov.cell_fraction:.0%}, hull {cov.hull_fraction:.0%}")
        ax.set_xlabel("x [px]")
        ax.set_ylabel("y [px]")
        fig.colorbar(im, ax=ax, label="corners per bin", shrink=0.8)
    fig.suptitle("corner coverage (grid = coverage check cells)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _plot_per_view_rms(result: StereoCalibrationResult, path: Path) -> Path:
    """Bars of the left, right and stereo reprojection RMS of every view (missing: not found or dropped)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(6, 0.45 * len(result.detections)), 3.8))
    names = list(result.detections)
    x = np.arange(len(names))
    lv = [result.left.per_view_rms_px.get(n, np.nan) for n in names]
    rv = [result.right.per_view_rms_px.get(n, np.nan) for n in names]
    sv = [
        math.sqrt(0.5 * (a * a + b * b)) if n in result.stereo_per_view_rms_px else np.nan
        for n in names
        for a, b in [result.stereo_per_view_rms_px.get(n, (np.nan, np.nan))]
    ]
    ax.bar(x - 0.27, lv, 0.27, label="left")
    ax.bar(x, rv, 0.27, label="right")
    ax.bar(x + 0.27, sv, 0.27, label="stereo")
    ax.set_xticks(x, names, rotation=60, fontsize=7)
    ax.set_ylabel("reprojection RMS [px]")
    ax.set_title("per-view RMS (missing bars: not found or dropped)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
