"""Calibration accuracy on rendered boards with exact truth (the figures of docs/calibration.md).

    python benchmarks/bench_calibration.py --board charuco11 --pairs 24 --seeds 1,2,3 --partial 0.4
    python benchmarks/bench_calibration.py --board chessboard --pairs 20 --seeds 1,2,3

For each seed: the largest relative error of fx, fy, cx, cy; the baseline error; the lens-model error (the true
model's undistorted rays re-projected with the estimated model, on a 33x25 grid) inside the convex hull of the
detected corners and over the whole image; the fraction of the image the hull covers; times.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration import (
    BoardSpec,
    CharucoSpec,
    ChessboardSpec,
    calibrate_from_detections,
    detect_board,
)
from vision_submaps.synthetic.boards import BoardRenderConfig, render_board_set

BOARDS: dict[str, BoardSpec] = {
    "chessboard": ChessboardSpec(9, 6, 0.03),
    "charuco7": CharucoSpec(7, 5, 0.04, 0.028),
    "charuco11": CharucoSpec(11, 8, 0.03, 0.022),
}


def model_error(
    K_t: NDArray[np.float64],
    d_t: NDArray[np.float64],
    K_e: NDArray[np.float64],
    d_e: NDArray[np.float64],
    size: tuple[int, int],
    corners: NDArray[np.float64],
) -> tuple[float, float, float]:
    """(max error over the image, max error inside the corners' hull, hull area fraction), pixels."""
    w, h = size
    grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 33), np.linspace(0, h - 1, 25)), -1).reshape(-1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rays = cv2.undistortPoints(grid.reshape(-1, 1, 2), K_t, d_t, criteria=crit).reshape(-1, 2)
    back, _ = cv2.projectPoints(
        np.column_stack([rays, np.ones(len(rays))]), np.zeros(3), np.zeros(3), K_e, d_e
    )
    err = np.linalg.norm(back.reshape(-1, 2) - grid, axis=1)
    hull = cv2.convexHull(corners.astype(np.float32))
    inside = np.array([cv2.pointPolygonTest(hull, (float(x), float(y)), False) >= 0 for x, y in grid])
    return float(err.max()), float(err[inside].max()), float(cv2.contourArea(hull) / (w * h))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--board", choices=sorted(BOARDS), default="charuco11")
    ap.add_argument("--pairs", type=int, default=24)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument(
        "--partial", type=float, default=0.4, help="fraction of views with the board partly out of view"
    )
    args = ap.parse_args()
    board = BOARDS[args.board]
    extra = (
        {"min_width_fraction": 0.45, "max_width_fraction": 0.95, "min_marker_px": 14.0}
        if args.board == "charuco11"
        else {}
    )
    for seed in (int(s) for s in args.seeds.split(",")):
        t0 = time.perf_counter()
        cfg = BoardRenderConfig(n_pairs=args.pairs, seed=seed, partial_fraction=args.partial, **extra)  # type: ignore[arg-type]
        bs = render_board_set(board, config=cfg)
        t1 = time.perf_counter()
        dl = [detect_board(p.left, board) for p in bs.pairs]
        dr = [detect_board(p.right, board) for p in bs.pairs]
        res = calibrate_from_detections([p.name for p in bs.pairs], dl, dr, bs.rig.image_size, board)
        t2 = time.perf_counter()
        est, true = res.rig, bs.rig
        k_err = max(
            abs(a[i] / b[i] - 1)
            for a, b in ((est.K_left, true.K_left), (est.K_right, true.K_right))
            for i in ((0, 0), (1, 1), (0, 2), (1, 2))
        )
        b_err = est.baseline_m / true.baseline_m - 1
        errs = [
            model_error(
                true.K_left, true.dist_left, est.K_left, est.dist_left, true.image_size, res.corners_left
            ),
            model_error(
                true.K_right, true.dist_right, est.K_right, est.dist_right, true.image_size, res.corners_right
            ),
        ]
        print(
            f"{args.board} seed {seed}: intrinsics {100 * k_err:.3f} %, baseline {100 * b_err:+.3f} %, "
            f"lens model hull/full {max(e[1] for e in errs):.3f}/{max(e[0] for e in errs):.3f} px, "
            f"hull covers {min(e[2] for e in errs):.0%}, stereo RMS {res.stereo_rms_px:.3f} px, "
            f"render {t1 - t0:.1f} s, calibrate {t2 - t1:.1f} s"
        )


if __name__ == "__main__":
    main()
