"""How many of a frame's landmark regions can be found again in the next frame by growing each region at its
grey level, instead of detecting the next frame again: the tracking lever of the real-time work, measured on
its own (not part of the pipeline).

    python benchmarks/bench_region_tracking.py [--world office_corridor] [--trajectory room_to_corridor]
                                               [--first 100] [--pairs 60]

For each pair of consecutive frames (t, t+1) of a rendered world: the left regions of frame t that became
stereo landmarks (``StereoFrontend``, the default settings on every pair) are grown again in the left image of
frame t+1. A region of grey level L (the least extreme grey of its pixels: the maximum for a dark region, the
minimum for a bright one) is grown from the most extreme pixel of t+1 inside its own pixel set, shifted by the
predicted motion, to the pixels beyond L connected to it (``cv2.floodFill``, 4-neighbours, as MSER). It counts
as found again when the grown set (``extremal.grow_at_level``) stays inside a window of its box widened by
half its size and its area is within 0.7-1.4 of the region's. Three predictions of the motion:

* ``none``: the region where it was;
* ``image shift``: one shift for the whole image (``cv2.phaseCorrelate`` of the two left images);
* ``true motion``: the image motion of the landmark's stereo point under the ground-truth relative pose of the
  cameras (``project_stereo`` before and after), the best a map's prediction could do.

Printed per prediction, as means per frame: the landmarks of frame t, how many were found again, how many of
those equal a region of frame t+1's own detection (same polarity, centre within 0.5 px, area within 10 %),
the median centre difference to that region, and the CPU ms of the growing; and the CPU ms of
``detect_regions`` on the same images for comparison.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.formats import read_tum
from vision_submaps.datasets.sequence import open_sequence
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.extremal import grow_at_level, region_levels
from vision_submaps.frontend.photometric import normalise_contrast
from vision_submaps.frontend.regions import EllipseRegions, _mser_candidates, detect_regions
from vision_submaps.frontend.stereo import StereoFrontend
from vision_submaps.mapping.observation import project_stereo
from vision_submaps.synthetic.generate import cached_sequence


def point_lists(
    grey: NDArray[np.uint8], regions: EllipseRegions, cfg: StereoConfig
) -> list[NDArray[np.int32]]:
    """The MSER point list of every kept region: the candidate with the same centre and area (the kept
    regions are candidates, indexed without change)."""
    center, _, area, _, lists = _mser_candidates(grey, cfg.regions)
    out = []
    for c, a in zip(regions.center_px, regions.area_px, strict=True):
        (k,) = np.flatnonzero((center == c).all(axis=1) & (area == a))[:1]
        out.append(np.asarray(lists.regions[k]).reshape(-1, 2))
    return out


def grow(
    grey: NDArray[np.uint8],
    prev: NDArray[np.uint8],
    pts: NDArray[np.int32],
    bright: bool,
    shift: NDArray[np.int64],
) -> tuple[float, float, float] | None:
    """The region of ``prev`` with pixels ``pts`` grown again in ``grey`` after ``shift``: (x, y, area) or None."""
    h, w = grey.shape
    (level,), _, _ = region_levels(prev, [pts], np.array([bright]))
    q = pts + shift[None, :]
    q = q[(q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)]
    if len(q) == 0:
        return None
    cur = grey[q[:, 1], q[:, 0]]
    j = int(cur.argmax() if bright else cur.argmin())
    (x0s, y0s), (x1s, y1s) = q.min(axis=0), q.max(axis=0)
    px, py = max(4, int(x1s - x0s + 1) // 2), max(4, int(y1s - y0s + 1) // 2)
    window = (
        max(0, int(x0s) - px),
        max(0, int(y0s) - py),
        min(w, int(x1s) + 1 + px),
        min(h, int(y1s) + 1 + py),
    )
    grown = grow_at_level(grey, (int(q[j, 0]), int(q[j, 1])), int(level), bright, window)
    if grown is None or not 0.7 * len(pts) <= grown[0] <= 1.4 * len(pts):
        return None
    return grown[1], grown[2], grown[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--world", default="office_corridor")
    ap.add_argument("--trajectory", default="room_to_corridor")
    ap.add_argument("--first", type=int, default=100, help="first frame")
    ap.add_argument("--pairs", type=int, default=60, help="consecutive frame pairs")
    args = ap.parse_args()
    seq_path = Path(cached_sequence(args.world, args.trajectory))
    seq = open_sequence(seq_path)
    cam = StereoCamera.from_rig(seq.rectified_rig)
    _, T_wc = read_tum(seq_path / "groundtruth" / "poses.tum")
    cfg = StereoConfig(parallel_detect=False, sparse_below=0)
    frames = [f for f in seq if args.first <= f.index <= args.first + args.pairs]
    names = ("none", "image shift", "true motion")
    sums = {k: np.zeros(4) for k in names}
    diffs: dict[str, list[float]] = {k: [] for k in names}
    detect_s, n_pairs = 0.0, 0
    with StereoFrontend(cam, cfg) as fe:
        res = fe.process(frames[0].left, frames[0].right)
        for a, b in zip(frames[:-1], frames[1:], strict=True):
            ga, gb = (normalise_contrast(f.left, cfg.contrast)[0] for f in (a, b))
            res_b = fe.process(b.left, b.right)
            t0 = time.process_time()
            det_b = detect_regions(gb, cfg.regions)
            detect_s += time.process_time() - t0
            lm = res.matches.left_index
            regions = res.regions_left
            lists = point_lists(ga, regions, cfg)
            bright = regions.contrast >= 0.0
            # The landmarks' points in camera a, moved into camera b by the true relative pose: the image motion
            # of each.
            X = res.landmarks.point_cam_m
            T_ba = np.linalg.inv(T_wc[b.index]) @ T_wc[a.index]
            z_a, _ = project_stereo(cam, X)
            z_b, _ = project_stereo(cam, X @ T_ba[:3, :3].T + T_ba[:3, 3])
            motion = z_b[:, :2] - z_a[:, :2]
            for name in names:
                t0 = time.process_time()
                if name == "image shift":
                    (sx, sy), _ = cv2.phaseCorrelate(ga.astype(np.float32), gb.astype(np.float32))
                    shifts = np.tile(np.round([sx, sy]).astype(np.int64), (len(lm), 1))
                elif name == "true motion":
                    shifts = np.round(motion).astype(np.int64)
                else:
                    shifts = np.zeros((len(lm), 2), np.int64)
                grown = [grow(gb, ga, lists[i], bool(bright[i]), s) for i, s in zip(lm, shifts, strict=True)]
                ms = 1e3 * (time.process_time() - t0)
                found = same = 0
                for i, g in zip(lm, grown, strict=True):
                    if g is None:
                        continue
                    found += 1
                    dist = np.linalg.norm(det_b.center_px - [g[0], g[1]], axis=1)
                    k = int(np.argmin(dist)) if dist.size else -1
                    if (
                        k >= 0
                        and dist[k] < 0.5
                        and abs(det_b.area_px[k] / g[2] - 1.0) < 0.1
                        and (det_b.contrast[k] >= 0) == bright[i]
                    ):
                        same += 1
                        diffs[name].append(float(dist[k]))
                sums[name] += [len(lm), found, same, ms]
            res, n_pairs = res_b, n_pairs + 1
    print(f"{seq_path.name}: {n_pairs} consecutive pairs from frame {args.first}")
    print(
        "| prediction | landmarks | found again | equal to a detected region | centre difference, median px | ms per image |"
    )
    print("|---|---|---|---|---|---|")
    for name in names:
        lm_n, found, same, ms = sums[name] / n_pairs
        med = float(np.median(diffs[name])) if diffs[name] else float("nan")
        print(f"| {name} | {lm_n:.1f} | {found:.1f} | {same:.1f} | {med:.3f} | {ms:.1f} |")
    print(f"detect_regions on the same images: {1e3 * detect_s / n_pairs:.1f} ms per image")


if __name__ == "__main__":
    main()
