"""Front-end benchmark: time per step on 640x480 pairs, Middlebury disparity accuracy, detector variants.

Usage::

    python benchmarks/bench_frontend.py [--data DIR] [--repeats 20] [--what speed,middlebury,variants]

* speed: ms per step (detect left, detect right, describe, match, triangulate) on rectified EuRoC V1_01
  frames cropped to 640x480, median over the repeats after two warm-up runs;
* middlebury: at the matched region centres, |disparity - truth| for the NCC and centroid refinements, and
  OpenCV StereoSGBM's error at the same points;
* variants: detector variants on EuRoC (regions per frame, frame-to-frame repeatability of the static
  camera, stereo matches, ms) and on Middlebury (matches, % within 2 px).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import torch

from vision_submaps.regions import detect_regions
from vision_submaps.rig import read_euroc_rig
from vision_submaps.stereo import StereoCamera, StereoConfig, StereoFrontend, match_regions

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
    cam = StereoCamera(rig.focal_px, float(rig.K_rect[1, 1]), rig.cx_px - x0, rig.cy_px, rig.baseline_m)
    return cam, pairs


def bench_speed(data: Path, repeats: int, cfg: StereoConfig) -> None:
    cam, pairs = euroc_640(data, 5)
    steps = [
        "detect_left",
        "detect_right",
        "describe",
        "detect_describe_wall",
        "match",
        "triangulate",
        "total",
    ]
    times: dict[str, list[float]] = {s: [] for s in steps}
    counts = []
    with StereoFrontend(cam, cfg) as fe:
        for k in range(2):
            fe.process(*pairs[k])
        for k in range(repeats):
            res = fe.process(*pairs[k % len(pairs)])
            for s in steps:
                times[s].append(res.timings_ms[s])
            counts.append((len(res.regions_left), len(res.regions_right), len(res.landmarks)))
    print(f"\nspeed: EuRoC V1_01 rectified, 640x480, {repeats} runs, torch threads {torch.get_num_threads()}, "
          f"parallel detection {cfg.parallel_detect}")  # fmt: skip
    print("| step | median ms | p90 ms |")
    print("|---|---|---|")
    for s in steps:
        v = sorted(times[s])
        print(f"| {s} | {statistics.median(v):.1f} | {v[int(0.9 * (len(v) - 1))]:.1f} |")
    # CPU time of each step in this thread (serial), less sensitive to other processes on the machine.
    cpu: dict[str, list[float]] = {
        s: [] for s in ("detect_left", "detect_right", "describe", "match", "triangulate")
    }
    with StereoFrontend(cam, replace(cfg, parallel_detect=False)) as fe:
        for k in range(repeats):
            left, right = pairs[k % len(pairs)]
            t0 = time.thread_time()
            rl = detect_regions(left, cfg.regions)
            t1 = time.thread_time()
            rr = detect_regions(right, cfg.regions)
            t2 = time.thread_time()
            dl = fe.describer.describe(left, rl.center_px, rl.shape_px2)
            dr = fe.describer.describe(right, rr.center_px, rr.shape_px2)
            t3 = time.thread_time()
            m = match_regions(left, right, rl, rr, dl, dr, cfg)
            t4 = time.thread_time()
            fe.landmarks_from_matches(rl, rr, dl, m)
            t5 = time.thread_time()
            for key, dt in zip(cpu, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=True):
                cpu[key].append(1e3 * dt)
    print("| step (serial, CPU time of the thread) | median ms |")
    print("|---|---|")
    for key, vals in cpu.items():
        print(f"| {key} | {statistics.median(vals):.1f} |")
    print(f"| sum | {sum(statistics.median(v) for v in cpu.values()):.1f} |")
    print(f"load average during the run: {os.getloadavg()[0]:.1f} (2 cores)")
    c = np.asarray(counts)
    print(
        f"regions left/right {c[:, 0].mean():.0f}/{c[:, 1].mean():.0f}, landmarks {c[:, 2].mean():.0f} per pair"
    )
    print("(with parallel detection the two images are detected and described in two threads at once)")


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
    parser.add_argument("--serial", action="store_true", help="detect left and right in one thread")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"data folder not found: {args.data}", file=sys.stderr)
        return 1
    cfg = StereoConfig(parallel_detect=not args.serial)
    what = args.what.split(",")
    if "speed" in what:
        bench_speed(args.data, args.repeats, cfg)
    if "middlebury" in what:
        bench_middlebury(args.data, cfg)
    if "variants" in what:
        bench_variants(args.data, cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
