"""The front end on real recordings: Middlebury disparity accuracy, EuRoC repeatability and stereo, Oxford smoke.

Skipped when the shared data folder is absent (see tests/conftest.py).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from tests.conftest import REPO_ROOT, shared_data
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.rectification import check_rectified
from vision_submaps.frontend.regions import detect_regions
from vision_submaps.frontend.stereo import StereoFrontend


def middlebury(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(left, right, ground-truth disparity with nan where unknown) of a Middlebury pair."""
    root = shared_data("stereo_pairs")
    if name in ("cones", "teddy"):
        folder = root / f"2003_{name}"
        left = cv2.imread(str(folder / "im2.png"), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(folder / "im6.png"), cv2.IMREAD_GRAYSCALE)
        gt = cv2.imread(str(folder / "disp2.png"), cv2.IMREAD_UNCHANGED).astype(np.float64) / 4.0
        gt[gt == 0] = np.nan
    else:
        folder = root / "2014_motorcycle_skimage"
        left = cv2.imread(str(folder / "motorcycle_left.png"), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(folder / "motorcycle_right.png"), cv2.IMREAD_GRAYSCALE)
        gt = np.load(folder / "motorcycle_disp.npz")["arr_0"].astype(np.float64)
        gt[~np.isfinite(gt)] = np.nan
    return left, right, gt


@pytest.mark.parametrize(("name", "min_matches"), [("cones", 50), ("teddy", 35), ("motorcycle", 150)])
def test_middlebury_disparity_at_region_centres(name: str, min_matches: int) -> None:
    left, right, gt = middlebury(name)
    with StereoFrontend(None, StereoConfig(max_disparity_px=100.0), expected_pairs=1) as fe:
        lm = fe.process(left, right).landmarks
    u = np.round(lm.center_px).astype(int)
    truth = gt[u[:, 1], u[:, 0]]
    known = np.isfinite(truth)
    err = np.abs(lm.disparity_px[known] - truth[known])
    assert len(lm) >= min_matches
    assert known.sum() >= 0.9 * len(lm)
    assert np.median(err) <= 0.5
    assert np.mean(err <= 2.0) >= 0.95


def euroc_pairs(indices: list[int]) -> tuple[Any, list[tuple[np.ndarray, np.ndarray]]]:
    from vision_submaps.camera.dataset_rigs import read_euroc_rig

    mav = shared_data("sequences", "euroc_v101_micro", "mav0")
    rig = read_euroc_rig(mav / "cam0" / "sensor.yaml", mav / "cam1" / "sensor.yaml")
    names = sorted(p.name for p in (mav / "cam0" / "data").glob("*.png"))
    pairs = []
    for i in indices:
        raw_l = cv2.imread(str(mav / "cam0" / "data" / names[i]), cv2.IMREAD_GRAYSCALE)
        raw_r = cv2.imread(str(mav / "cam1" / "data" / names[i]), cv2.IMREAD_GRAYSCALE)
        pairs.append((raw_l, raw_r))
    return rig, pairs


def test_euroc_static_repeatability_and_stereo() -> None:
    """Static platform: ≥ 80 % of the regions of frame t found again (same place, same shape) in t+1."""
    rig, pairs = euroc_pairs(list(range(6)))
    rect = [rig.rectify_pair(l, r) for l, r in pairs]
    regions = [detect_regions(l) for l, _ in rect]
    rates = []
    for a, b in zip(regions[:-1], regions[1:], strict=True):
        d = np.linalg.norm(a.center_px[:, None, :] - b.center_px[None, :, :], axis=2)
        j = np.argmin(d, axis=1)
        same_size = np.abs(np.log(a.area_px / b.area_px[j])) < np.log(1.4)
        rates.append(np.mean((d[np.arange(len(a)), j] < 1.5) & same_size))
    assert min(rates) >= 0.8, rates
    with StereoFrontend(rig, expected_pairs=1) as fe:
        lm = fe.process(*rect[0]).landmarks
    assert len(lm) >= 100
    # The room is 2-8 m deep; no landmark behind the camera or at absurd range.
    depth = lm.point_cam_m[:, 2]
    assert np.all(depth > 0.3) and np.percentile(depth, 95) < 10.0


def test_euroc_rectification_check() -> None:
    rig, pairs = euroc_pairs([0])
    raw_l, raw_r = pairs[0]
    raw = check_rectified(raw_l, raw_r)
    assert not raw.rectified and raw.median_abs_dy_px > 5.0
    ok = check_rectified(*rig.rectify_pair(raw_l, raw_r))
    assert ok.rectified and ok.median_abs_dy_px < 0.5


def _oxford_module():
    spec = importlib.util.spec_from_file_location(
        "oxford_affine", REPO_ROOT / "benchmarks" / "oxford_affine.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_oxford_graf_smoke() -> None:
    """graf 1→2 (20° viewpoint change): the filtered detector repeats ≥ 70 % and matches ≥ 30 %."""
    folder: Path = shared_data("region_benchmarks_oxford_affine", "graf")
    ox = _oxford_module()
    from vision_submaps.frontend.descriptors import RegionDescriptor

    g1 = cv2.imread(str(folder / "img1.png"), cv2.IMREAD_GRAYSCALE)
    g2 = cv2.imread(str(folder / "img2.png"), cv2.IMREAD_GRAYSCALE)
    h = ox.read_homography(folder / "H1to2p")
    r1, r2 = detect_regions(g1), detect_regions(g2)
    desc = RegionDescriptor()
    res = ox.evaluate_pair(
        r1,
        r2,
        h,
        desc.describe(g1, r1.center_px, r1.shape_px2),
        desc.describe(g2, r2.center_px, r2.shape_px2),
    )
    assert res["repeatability"] >= 0.7
    assert res["matching_score"] >= 0.3
