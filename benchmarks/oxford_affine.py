"""Oxford affine-covariant regions benchmark (Mikolajczyk et al., IJCV 2005): repeatability and matching score.

Protocol (as in the reference repeatability code and VLBenchmarks' homography consistency model):

* regions of image 1 are mapped into image K with the homography linearised at their centres (``Σ' = J Σ J^T``)
  and those of image K back into image 1; only regions whose ellipse lies inside both images are kept;
* a pair (a in image 1, b in image K mapped back) is a correspondence when its overlap error
  ``1 - |A ∩ B| / |A ∪ B|`` is at most 40 %, computed after scaling both ellipse shapes (about their own
  centres) so that region a has radius 30 px;
* correspondences are made one-to-one greedily by decreasing overlap; repeatability = #correspondences /
  min(#regions 1, #regions K);
* matching score: descriptors are matched one-to-one greedily by distance; a descriptor match counts when it
  is also the geometric one-to-one correspondence; score = #correct matches / min(#regions 1, #regions K).

Usage::

    python benchmarks/oxford_affine.py [--data DIR] [--scenes graf,wall,boat,bikes,leuven] [--variants ...]
    python benchmarks/oxford_affine.py --landmarks [--worlds DIR] [--variants ...]

Prints one table per measure (rows: scene and image pair, columns: detector variants). With ``--landmarks``
it prints instead, per variant, the mean regions and stereo landmarks per frame and the median CPU time of
``detect_regions`` on 36 rendered frames (the first 9 of every 60th frame of four cached synthetic worlds).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from functools import partial
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.rig import StereoRig
from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.datasets.sequence import open_sequence
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.descriptors import DescriptorConfig, RegionDescriptor
from vision_submaps.frontend.ellipses import ellipse_axes, ellipse_iou
from vision_submaps.frontend.regions import (
    EllipseRegions,
    RegionConfig,
    as_grey_u8,
    detect_regions,
    plain_mser_regions,
)
from vision_submaps.frontend.stereo import StereoFrontend

DEFAULT_DATA = Path(
    os.environ.get("VISION_SUBMAPS_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
SCENES = ("graf", "wall", "boat", "bikes", "leuven")
MAX_OVERLAP_ERROR = 0.4
NORMALISED_RADIUS_PX = 30.0


def read_homography(path: Path) -> NDArray[np.float64]:
    """3x3 homography (image 1 pixels -> image K pixels) from an Oxford ``H1toKp`` text file."""
    h = np.loadtxt(path, dtype=np.float64)
    if h.shape != (3, 3) or not np.all(np.isfinite(h)):
        raise ValueError(f"{path}: expected a finite 3x3 matrix, got shape {h.shape}")
    return h / h[2, 2]


def warp_ellipses(
    center: NDArray[np.float64], shape: NDArray[np.float64], h: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Map ellipses through a homography linearised at each centre: (N, 2), (N, 2, 2) -> same shapes."""
    xh = np.c_[center, np.ones(len(center))] @ h.T
    w = xh[:, 2]
    c2 = xh[:, :2] / w[:, None]
    # Jacobian of x' = (h0 x) / (h2 x): (h_ij - x'_i h_2j) / w.
    jac = (h[None, :2, :2] - c2[:, :, None] * h[None, 2:3, :2]) / w[:, None, None]
    return c2, jac @ shape @ np.transpose(jac, (0, 2, 1))


def inside_image(
    center: NDArray[np.float64], shape: NDArray[np.float64], size_wh: tuple[int, int]
) -> NDArray[np.bool_]:
    """(N,) True where the ellipse's bounding box lies inside an image of size (width, height)."""
    hw, hh = np.sqrt(shape[:, 0, 0]), np.sqrt(shape[:, 1, 1])
    w, h = size_wh
    return (
        (center[:, 0] - hw >= 0)
        & (center[:, 0] + hw <= w - 1)
        & (center[:, 1] - hh >= 0)
        & (center[:, 1] + hh <= h - 1)
    )


def greedy_one_to_one(
    i: NDArray[np.intp], j: NDArray[np.intp], order_key: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """Greedy bipartite matching: visit pairs by increasing ``order_key``; keep a pair if both ends are free."""
    used_i: set[int] = set()
    used_j: set[int] = set()
    keep = np.zeros(i.shape[0], dtype=bool)
    for k in np.argsort(order_key, kind="stable").tolist():
        a, b = int(i[k]), int(j[k])
        if a not in used_i and b not in used_j:
            used_i.add(a)
            used_j.add(b)
            keep[k] = True
    return keep


def evaluate_pair(
    ra: EllipseRegions,
    rb: EllipseRegions,
    h_ab: NDArray[np.float64],
    desc_a: NDArray[np.float32] | None = None,
    desc_b: NDArray[np.float32] | None = None,
) -> dict[str, float]:
    """Repeatability (and matching score if descriptors are given) of regions ``ra`` (image 1) and ``rb``.

    Returns:
        dict with n_a, n_b (regions in the common part), correspondences, repeatability, and (with
        descriptors) correct_matches, matching_score.
    """
    size_a, size_b = ra.image_size, rb.image_size
    ca_in_b, sa_in_b = warp_ellipses(ra.center_px, ra.shape_px2, h_ab)
    cb_in_a, sb_in_a = warp_ellipses(
        rb.center_px, rb.shape_px2, np.asarray(np.linalg.inv(h_ab), dtype=np.float64)
    )
    keep_a = inside_image(ra.center_px, ra.shape_px2, size_a) & inside_image(ca_in_b, sa_in_b, size_b)
    keep_b = inside_image(rb.center_px, rb.shape_px2, size_b) & inside_image(cb_in_a, sb_in_a, size_a)
    ia_all, ib_all = np.nonzero(keep_a)[0], np.nonzero(keep_b)[0]
    ca, sa = ra.center_px[ia_all], ra.shape_px2[ia_all]
    cb, sb = cb_in_a[ib_all], sb_in_a[ib_all]
    n_a, n_b = len(ia_all), len(ib_all)
    out: dict[str, float] = {"n_a": n_a, "n_b": n_b}
    if n_a == 0 or n_b == 0:
        out.update(correspondences=0, repeatability=0.0, correct_matches=0, matching_score=0.0)
        return out
    rad_a = np.sqrt(np.prod(ellipse_axes(sa)[0], axis=1))  # radius of the equal-area circle
    rad_b = np.sqrt(np.prod(ellipse_axes(sb)[0], axis=1))
    # Candidate pairs: centres within 4 radii of region a, area ratio above 1 - max overlap error.
    d2 = np.sum((ca[:, None, :] - cb[None, :, :]) ** 2, axis=2)
    ar = np.minimum(rad_a[:, None], rad_b[None, :]) ** 2 / np.maximum(rad_a[:, None], rad_b[None, :]) ** 2
    pa, pb = np.nonzero((d2 < (4.0 * rad_a[:, None]) ** 2) & (ar > 1.0 - MAX_OVERLAP_ERROR))
    scale2 = (NORMALISED_RADIUS_PX / rad_a[pa]) ** 2
    iou = ellipse_iou(ca[pa], sa[pa] * scale2[:, None, None], cb[pb], sb[pb] * scale2[:, None, None], 400)
    good = iou >= 1.0 - MAX_OVERLAP_ERROR
    pa, pb, iou = pa[good], pb[good], iou[good]
    one = greedy_one_to_one(pa, pb, -iou)
    n_corr = int(one.sum())
    out.update(correspondences=n_corr, repeatability=n_corr / min(n_a, n_b))
    if desc_a is not None and desc_b is not None:
        geo = {(int(a), int(b)) for a, b in zip(pa[one], pb[one], strict=True)}
        da, db = desc_a[ia_all].astype(np.float64), desc_b[ib_all].astype(np.float64)
        dist = np.sqrt(np.maximum(2.0 - 2.0 * da @ db.T, 0.0))
        k = min(10, n_b)
        nn = np.argpartition(dist, k - 1, axis=1)[:, :k]
        mi = np.repeat(np.arange(n_a), k)
        mj = nn.ravel()
        sel = greedy_one_to_one(mi, mj, dist[mi, mj])
        correct = sum((int(a), int(b)) in geo for a, b in zip(mi[sel], mj[sel], strict=True))
        out.update(correct_matches=correct, matching_score=correct / min(n_a, n_b))
    return out


Detector = Callable[[NDArray[np.uint8]], EllipseRegions]


def variant_configs() -> dict[str, tuple[RegionConfig, DescriptorConfig]]:
    """The ``detect_regions`` variants compared in docs/frontend.md: name -> (region config, descriptor)."""
    default = RegionConfig()
    upright, oriented = DescriptorConfig(upright=True), DescriptorConfig(upright=False)
    unfiltered = replace(
        default,
        min_area_px=60,
        max_area_frac=0.0281,
        min_fill=0.0,
        min_axis_ratio=0.0,
        min_minor_px=0.0,
        min_contrast=0.0,
        border_px=0.0,
        nms_iou=1.0,
        max_regions=100_000,
    )
    search_60 = replace(
        default,
        min_area_px=60,
        max_area_frac=0.05,
        min_fill=0.45,
        min_axis_ratio=0.0,
        min_contrast=15.0,
        ring_scale=1.7,
        nms_keep="largest",
    )
    search_30 = replace(
        default, max_area_frac=0.05, min_axis_ratio=0.0, min_contrast=20.0, ring_scale=1.7, nms_iou=0.9
    )
    persistence = replace(default, nms_keep="persistence")
    return {
        "default": (default, upright),
        "default_oriented": (default, oriented),
        "min_area_60": (replace(default, min_area_px=60), upright),
        "no_nms_min_area_60": (replace(default, min_area_px=60, nms_iou=1.0), upright),
        "no_nms": (replace(default, nms_iou=1.0), upright),
        "nms_0.6": (replace(default, nms_iou=0.6), upright),
        "nms_0.9": (replace(default, nms_iou=0.9), upright),
        "nms_0.95": (replace(default, nms_iou=0.95), upright),
        "keep_largest": (replace(default, nms_keep="largest"), upright),
        "max_area_0.05": (replace(default, max_area_frac=0.05), upright),
        "max_area_0.1": (replace(default, max_area_frac=0.1), upright),
        "min_fill_0.35": (replace(default, min_fill=0.35), upright),
        "no_axis_ratio": (replace(default, min_axis_ratio=0.0), upright),
        "min_minor_3": (replace(default, min_minor_px=3.0), upright),
        "min_contrast_20": (replace(default, min_contrast=20.0), upright),
        "border_0": (replace(default, border_px=0.0), upright),
        "max_regions_300": (replace(default, max_regions=300), upright),
        # OpenCV's MSER sizes (60 px to 14400 px on 800x640) through detect_regions, no filter, no suppression.
        "unfiltered_min_area_60": (unfiltered, upright),
        "unfiltered_nms_0.9": (replace(unfiltered, nms_iou=0.9), upright),
        # Best of the coordinate search on graf + wall (docs/frontend.md), with and without the 60 px floor.
        "search_min_area_60": (search_60, upright),
        "search_min_area_30": (search_30, upright),
        # Suppression ordered by nest persistence instead of contrast (RegionConfig.nms_keep).
        "persistence": (persistence, upright),
        "persistence_nms_0.6": (replace(persistence, nms_iou=0.6), upright),
        "persistence_nms_0.9": (replace(persistence, nms_iou=0.9), upright),
        # MSER on the image resized 2x (sub-pixel region boundaries), delta 6, regions up to 5 % of the image.
        "upsample_2": (replace(default, mser_upsample=2.0), upright),
        "upsample_2_delta_6": (
            replace(default, mser_upsample=2.0, mser_delta=6, max_area_frac=0.05),
            upright,
        ),
        "upsample_1.5": (replace(default, mser_upsample=1.5), upright),
        # MSER on the image at half size (a quarter of the pixels), the moments mapped back.
        "half_size": (replace(default, mser_upsample=0.5), upright),
        # The same, each kept region measured again in the full-size image (RegionConfig.full_res_regions).
        "half_size_full_res": (replace(default, mser_upsample=0.5, full_res_regions=True), upright),
    }


def variants() -> dict[str, tuple[Detector, DescriptorConfig]]:
    """The detector/descriptor variants compared in docs/frontend.md (plain MSER and the configs above)."""
    out: dict[str, tuple[Detector, DescriptorConfig]] = {
        "plain_mser": (plain_mser_regions, DescriptorConfig(upright=True))
    }
    for name, (rcfg, dcfg) in variant_configs().items():
        out[name] = (partial(detect_regions, cfg=rcfg), dcfg)
    return out


WORLDS = (
    "office_corridor-room_to_corridor",
    "two_rooms-through",
    "studio-tour",
    "ring-loop",
)


def rendered_pairs(
    worlds_dir: Path, per_world: int = 9, stride: int = 60
) -> list[tuple[StereoRig, NDArray[np.uint8], NDArray[np.uint8]]]:
    """The first ``per_world`` of every ``stride``-th rectified pair of each cached world of :data:`WORLDS`.

    A world is cached as ``<world>-<hash>``; when several renders of one world are cached the longest is used.
    """
    pairs = []
    for world in WORLDS:
        folders = sorted(
            worlds_dir.glob(f"{world}-*"), key=lambda f: (-len(list((f / "left").iterdir())), f.name)
        )
        if not folders:
            raise FileNotFoundError(f"no cached render of {world} in {worlds_dir}")
        seq = open_sequence(folders[0])
        n = 0
        for frame in seq:
            if frame.index % stride == 0:
                pairs.append((seq.rectified_rig, frame.left, frame.right))
                n += 1
            if n >= per_world:
                break
    return pairs


def rendered_landmarks(
    rcfg: RegionConfig, pairs: list[tuple[StereoRig, NDArray[np.uint8], NDArray[np.uint8]]]
) -> tuple[float, float, float]:
    """Mean regions (left), stereo landmarks per frame and CPU ms of ``detect_regions`` per image on ``pairs``."""
    regions, landmarks, ms = [], [], []
    # The variant's settings on every pair (no switch to the sparse-scene settings).
    cfg = StereoConfig(regions=rcfg, parallel_detect=False, sparse_below=0)
    with StereoFrontend(None, cfg) as fe:
        for rig, left, right in pairs:
            fe.camera = StereoCamera.from_rig(rig)
            res = fe.process(left, right)
            regions.append(len(res.regions_left))
            landmarks.append(len(res.landmarks))
            ms += [res.timings_ms["detect_left"], res.timings_ms["detect_right"]]
    return float(np.mean(regions)), float(np.mean(landmarks)), float(np.median(ms))


def run(
    data: Path, scenes: list[str], names: list[str]
) -> dict[str, dict[tuple[str, int], dict[str, float]]]:
    """Evaluate the named variants on scenes x pairs 1->2..6; results[variant][(scene, k)] = measures."""
    all_variants = variants()
    results: dict[str, dict[tuple[str, int], dict[str, float]]] = {n: {} for n in names}
    for scene in scenes:
        folder = data / scene
        imgs = [as_grey_u8(cv2.imread(str(folder / f"img{k}.png"), cv2.IMREAD_COLOR)) for k in range(1, 7)]
        for name in names:
            detector, dcfg = all_variants[name]
            describer = RegionDescriptor(dcfg)
            t0 = time.perf_counter()
            regs = [detector(g) for g in imgs]
            descs = [describer.describe(g, r.center_px, r.shape_px2) for g, r in zip(imgs, regs, strict=True)]
            t_ms = 1e3 * (time.perf_counter() - t0) / 6
            for k in range(2, 7):
                h = read_homography(folder / f"H1to{k}p")
                res = evaluate_pair(regs[0], regs[k - 1], h, descs[0], descs[k - 1])
                res["ms_per_image"] = t_ms
                res["regions_img1"] = len(regs[0])
                results[name][(scene, k)] = res
    return results


def print_tables(results: dict[str, dict[tuple[str, int], dict[str, float]]]) -> None:
    names = list(results)
    keys = list(next(iter(results.values())).keys())
    for measure, fmt in (
        ("repeatability", "{:6.1f}"),
        ("matching_score", "{:6.1f}"),
        ("correspondences", "{:6.0f}"),
    ):
        print(f"\n{measure} ({'%' if measure != 'correspondences' else 'count'})")
        print("| scene | pair | " + " | ".join(names) + " |")
        print("|---|---|" + "---|" * len(names))
        for scene, k in keys:
            vals = []
            for n in names:
                v = results[n][(scene, k)][measure]
                vals.append(fmt.format(100 * v if measure != "correspondences" else v))
            print(f"| {scene} | 1→{k} | " + " | ".join(vals) + " |")
        means = []
        for n in names:
            v = float(np.mean([results[n][key][measure] for key in keys]))
            means.append(fmt.format(100 * v if measure != "correspondences" else v))
        print("| mean | | " + " | ".join(means) + " |")
    print("\nregions in img1 / ms per image (detect + describe)")
    scenes = sorted({s for s, _ in keys}, key=[s for s, _ in keys].index)
    for n in names:
        row = [f"{scene}: {results[n][(scene, 2)]['regions_img1']:.0f} / {results[n][(scene, 2)]['ms_per_image']:.0f} ms"
               for scene in scenes]  # fmt: skip
        print(f"{n}: " + ", ".join(row))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA / "region_benchmarks_oxford_affine")
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--variants", default="plain_mser,default,default_oriented")
    parser.add_argument(
        "--landmarks",
        action="store_true",
        help="instead: regions, stereo landmarks per frame and detection ms on 36 rendered frames",
    )
    parser.add_argument("--worlds", type=Path, default=Path.home() / ".cache" / "vision_submaps" / "worlds")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"data folder not found: {args.data}", file=sys.stderr)
        return 1
    names = args.variants.split(",")
    unknown = set(names) - set(variants())
    if unknown:
        print(f"unknown variants {sorted(unknown)}; known: {sorted(variants())}", file=sys.stderr)
        return 1
    if args.landmarks:
        configs = variant_configs()
        pairs = rendered_pairs(args.worlds)
        print(f"rendered frames: {len(pairs)} (first 9 of every 60th frame of {', '.join(WORLDS)})")
        print("| variant | regions (left) | landmarks per frame | detect_regions CPU ms per image (median) |")
        print("|---|---|---|---|")
        for name in names:
            if name not in configs:
                print(f"| {name} | (not a RegionConfig variant) | | |")
                continue
            n_reg, n_lm, ms = rendered_landmarks(configs[name][0], pairs)
            print(f"| {name} | {n_reg:.1f} | {n_lm:.2f} | {ms:.1f} |")
        return 0
    print_tables(run(args.data, args.scenes.split(","), names))
    return 0


if __name__ == "__main__":
    sys.exit(main())
