"""Front-end benchmark: time per step on 640x480 pairs, Middlebury disparity accuracy, detector variants.

Usage::

    python benchmarks/bench_frontend.py [--data DIR] [--repeats 20] [--what speed,middlebury,variants] [--sequence DIR]
        [--set FIELD=VALUE ...]

* speed: ms per step (detect left, detect right, describe, match, triangulate; CPU and wall time, and the
  CPU time of the sub-steps: MSER, moments, filters, suppression, patches, SIFT, descriptor matching, NCC) on
  rectified EuRoC V1_01 frames cropped to 640x480 or on a sequence (``--sequence DIR``, e.g. a cached
  synthetic world), the right image in a worker process (the default), in a second thread, and serial;
  median over the repeats after four warm-up runs, with OpenCV's, OpenMP's and BLAS's own thread pools limited
  to one thread as in the pipeline (``run``);
* middlebury: at the matched region centres, |disparity - truth| for the NCC and centroid refinements, and
  OpenCV StereoSGBM's error at the same points;
* variants: detector variants on EuRoC (regions per frame, frame-to-frame repeatability of the static
  camera, stereo matches, ms) and on Middlebury (matches, % within 2 px).

``--set FIELD=VALUE`` changes a ``StereoConfig`` field for speed and middlebury, e.g.
``--set regions.experimental.nms_keep=persistence`` or ``--set regions.experimental.mser_upsample=2`` (the section's
experimental settings: ``vision-submaps config --defaults``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from vision_submaps.camera.dataset_rigs import read_euroc_rig
from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.config import load_config
from vision_submaps.datasets.sequence import open_sequence
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.regions import detect_regions
from vision_submaps.frontend.stereo import StereoFrontend
from vision_submaps.run.runner import single_threaded_libraries

DEFAULT_DATA = Path(
    os.environ.get("VISION_SUBMAPS_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)


def euroc_640(data: Path, n: int) -> tuple[StereoCamera, list[tuple[np.ndarray, np.ndarray]]]:
    """n rectified EuRoC pairs cropped to 640x480 (centre crop; the principal point is shifted)."""
    mav = data / "sequences" / "euroc_v101_micro" / "mav0"
    rig = read_euroc_rig(mav / "cam0" / "sensor.yaml", mav / "cam1" / "sensor.yaml")
    names = sorted(p.name for p in (mav / "cam0" / "data").glob("*.png"))[:n]
    x0 = (752 - 640) // 2
    pairs = []
    for name in names:
        left, right = rig.rectify_pair(
            cv2.imread(str(mav / "cam0" / "data" / name), 0), cv2.imread(str(mav / "cam1" / "data" / name), 0)
        )
        pairs.append(
            (np.ascontiguousarray(left[:, x0 : x0 + 640]), np.ascontiguousarray(right[:, x0 : x0 + 640]))
        )
    cam = StereoCamera(
        rig.focal_px, float(rig.K_rect[1, 1]), rig.cx_px - x0, rig.cy_px, rig.baseline_m, 640, 480
    )
    return cam, pairs


def sequence_pairs(path: Path, n: int, stride: int) -> tuple[Any, list[tuple[np.ndarray, np.ndarray]]]:
    """Every ``stride``-th rectified pair (at most n) of a sequence in the project layout, and its rig."""
    seq = open_sequence(path)
    pairs = []
    for frame in seq:
        if frame.index % stride == 0:
            pairs.append((frame.left, frame.right))
        if len(pairs) >= n:
            break
    return seq.rectified_rig, pairs


def bench_speed(data: Path, repeats: int, cfg: StereoConfig, sequence: Path | None = None) -> None:
    if sequence is None:
        cam, pairs = euroc_640(data, 5)
        what = "EuRoC V1_01 rectified, cropped to 640x480"
    else:
        cam, pairs = sequence_pairs(sequence, 10, 40)
        what = f"{sequence.name}, {pairs[0][0].shape[1]}x{pairs[0][0].shape[0]}, every 40th frame"
    steps = ["detect_left", "detect_right", "describe", "detect_wall", "describe_wall", "match", "triangulate",
             "total", "cpu_total"]  # fmt: skip
    steps += [f"{side}_{k}" for side in ("left", "right") for k in ("mser", "moments", "filters", "suppress",
                                                                     "patches", "sift")]  # fmt: skip
    steps += ["match_descriptors", "match_ncc"]
    rows: dict[str, dict[str, float]] = {}
    counts = []
    load0 = os.getloadavg()[0]
    with single_threaded_libraries():  # as in a run: the front end's own threads only
        modes = {
            "right in a process": replace(cfg, parallel_detect=True, right_in_process=True),
            "two threads": replace(cfg, parallel_detect=True, right_in_process=False),
            "serial": replace(cfg, parallel_detect=False),
        }
        for mode, mode_cfg in modes.items():
            times: dict[str, list[float]] = {s: [] for s in steps}
            with StereoFrontend(cam, mode_cfg) as fe:
                fe.wait_for_worker()
                for k in range(4):
                    fe.process(*pairs[k % len(pairs)])
                for k in range(repeats):
                    res = fe.process(*pairs[k % len(pairs)])
                    for s in steps:
                        times[s].append(res.timings_ms[s])
                    counts.append((len(res.regions_left), len(res.regions_right), len(res.landmarks),
                                   res.timings_ms["described_left"], res.timings_ms["described_right"]))  # fmt: skip
            rows[mode] = {s: statistics.median(v) for s, v in times.items()}
    print(
        f"\nspeed: {what}, {repeats} runs, torch threads {torch.get_num_threads()}, "
        f"cores {sorted(os.sched_getaffinity(0))}; median ms"
    )
    print("(detect_*, describe, left_*, right_*: CPU time of the thread that ran the step; *_wall, match, match_*,"
          " triangulate, total: wall; cpu_total: process CPU time per pair)")  # fmt: skip
    print("| step | " + " | ".join(rows) + " |")
    print("|---|" + "---|" * len(rows))
    for s in steps:
        print(f"| {s} | " + " | ".join(f"{rows[m][s]:.1f}" for m in rows) + " |")
    print(f"load average (1 min) before / after the runs: {load0:.1f} / {os.getloadavg()[0]:.1f}"
          f" ({os.cpu_count()} cores)")  # fmt: skip
    c = np.asarray(counts)
    print(f"regions left/right {c[:, 0].mean():.0f}/{c[:, 1].mean():.0f} (described {c[:, 3].mean():.0f}/"
          f"{c[:, 4].mean():.0f}), landmarks {c[:, 2].mean():.0f} per pair")  # fmt: skip


def middlebury(data: Path, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    root = data / "stereo_pairs"
    if name in ("cones", "teddy"):
        f = root / f"2003_{name}"
        left, right = cv2.imread(str(f / "im2.png"), 0), cv2.imread(str(f / "im6.png"), 0)
        gt = cv2.imread(str(f / "disp2.png"), cv2.IMREAD_UNCHANGED).astype(np.float64) / 4.0
        gt[gt == 0] = np.nan
        return left, right, gt, 64
    f = root / "2014_motorcycle_skimage"
    left, right = (
        cv2.imread(str(f / "motorcycle_left.png"), 0),
        cv2.imread(str(f / "motorcycle_right.png"), 0),
    )
    gt = np.load(f / "motorcycle_disp.npz")["arr_0"].astype(np.float64)
    gt[~np.isfinite(gt)] = np.nan
    return left, right, gt, 80


def sgbm(left: np.ndarray, right: np.ndarray, num_disp: int) -> np.ndarray:
    block = 5
    m = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num_disp, blockSize=block, P1=8 * block * block, P2=32 * block * block,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_HH,
    )  # fmt: skip
    d = m.compute(left, right).astype(np.float64) / 16.0
    d[d <= 0] = np.nan
    return d


def errors_at(lm_center: np.ndarray, disp: np.ndarray, gt: np.ndarray) -> np.ndarray:
    u = np.round(lm_center).astype(int)
    return np.abs(disp - gt[u[:, 1], u[:, 0]])


def fmt_err(e: np.ndarray) -> str:
    e = e[np.isfinite(e)]
    if e.size == 0:
        return "n/a | n/a | n/a"
    return f"{np.median(e):.2f} | {100 * np.mean(e <= 1):.1f} | {100 * np.mean(e <= 2):.1f}"


def bench_middlebury(data: Path, cfg: StereoConfig) -> None:
    print("\nmiddlebury: error |d - d_true| at matched region centres (px): median | % <= 1 px | % <= 2 px")
    print(
        "| pair | refine | regions L/R | matches (with truth) | ours median | ≤1 | ≤2 | SGBM median | ≤1 | ≤2 | SGBM invalid |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in ("cones", "teddy", "motorcycle"):
        left, right, gt, nd = middlebury(data, name)
        dense = sgbm(left, right, nd)
        for refine in ("ncc", "centroid"):
            c = replace(cfg, refine=refine, max_disparity_px=100.0)
            with StereoFrontend(None, c) as fe:
                res = fe.process(left, right)
            lm = res.landmarks
            e = errors_at(lm.center_px, lm.disparity_px, gt)
            u = np.round(lm.center_px).astype(int)
            e_sgbm = errors_at(lm.center_px, dense[u[:, 1], u[:, 0]], gt)
            invalid = np.mean(~np.isfinite(dense[u[:, 1], u[:, 0]])) * 100
            print(f"| {name} | {refine} | {len(res.regions_left)}/{len(res.regions_right)} | {len(lm)} "
                  f"({int(np.isfinite(e).sum())}) | {fmt_err(e)} | {fmt_err(e_sgbm)} | {invalid:.0f} % |")  # fmt: skip


def bench_variants(data: Path, cfg: StereoConfig) -> None:
    base = cfg.regions
    variants = {
        "default": base,
        "no filters, no NMS (≈ plain MSER)": replace(
            base,
            min_contrast=0.0,
            min_fill=0.0,
            min_axis_ratio=0.0,
            min_minor_px=0.0,
            nms_iou=1.0,
            border_px=0.0,
        ),
        "no NMS": replace(base, nms_iou=1.0),
        "NMS IoU 0.6": replace(base, nms_iou=0.6),
        "keep largest in nest": replace(base, nms_keep="largest"),
        "delta 3": replace(base, mser_delta=3),
        "max variation 0.5": replace(base, mser_max_variation=0.5),
        "graph segmentation": replace(base, detector="graph"),
        "MSER on the 2x image, delta 6, max area 5 %": replace(
            base, mser_upsample=2.0, mser_delta=6, max_area_frac=0.05
        ),
    }
    cam, pairs = euroc_640(data, 6)
    mb = [middlebury(data, n) for n in ("cones", "teddy", "motorcycle")]
    print("\nvariants: EuRoC 640x480 (regions/frame, repeatability frame t -> t+1, stereo matches, ms/pair) and"
          " Middlebury (matches, % within 2 px; cones / teddy / motorcycle)")  # fmt: skip
    print("| variant | regions | repeat. % | matches | ms/pair | Middlebury matches | Middlebury ≤2 px % |")
    print("|---|---|---|---|---|---|---|")
    for name, rcfg in variants.items():
        c = replace(cfg, regions=rcfg)
        regs = [detect_regions(left, rcfg) for left, _ in pairs]
        rates = []
        for a, b in zip(regs[:-1], regs[1:], strict=True):
            d = np.linalg.norm(a.center_px[:, None, :] - b.center_px[None, :, :], axis=2)
            j = np.argmin(d, axis=1)
            same = np.abs(np.log(a.area_px / b.area_px[j])) < np.log(1.4)
            rates.append(np.mean((d[np.arange(len(a)), j] < 1.5) & same))
        with StereoFrontend(cam, c) as fe:
            fe.process(*pairs[0])
            t0 = time.perf_counter()
            n_match = [len(fe.process(*p).landmarks) for p in pairs]
            ms = 1e3 * (time.perf_counter() - t0) / len(pairs)
        mm, within = [], []
        with StereoFrontend(None, replace(c, max_disparity_px=100.0)) as fe:
            for left, right, gt, _ in mb:
                lm = fe.process(left, right).landmarks
                e = errors_at(lm.center_px, lm.disparity_px, gt)
                e = e[np.isfinite(e)]
                mm.append(str(len(lm)))
                within.append(f"{100 * np.mean(e <= 2):.1f}" if e.size else "n/a")
        print(f"| {name} | {np.mean([len(r) for r in regs]):.0f} | {100 * np.mean(rates):.1f} | "
              f"{np.mean(n_match):.0f} | {ms:.0f} | {' / '.join(mm)} | {' / '.join(within)} |")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--what", default="speed,middlebury,variants")
    parser.add_argument("--sequence", type=Path, default=None, help="speed on this sequence instead of EuRoC")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="StereoConfig override, e.g. regions.mser_delta=4 or regions.experimental.nms_keep=persistence (repeatable)",
    )
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"data folder not found: {args.data}", file=sys.stderr)
        return 1
    cfg = load_config(StereoConfig, overrides=args.set)
    what = args.what.split(",")
    if "speed" in what:
        bench_speed(args.data, args.repeats, cfg, args.sequence)
    if "middlebury" in what:
        bench_middlebury(args.data, cfg)
    if "variants" in what:
        bench_variants(args.data, cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
