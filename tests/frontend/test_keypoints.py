"""Corner keypoints of a stereo pair: matched along the rows at the right disparity."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vision_submaps.core.errors import ConfigError
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.keypoints import KeypointConfig, row_matches, stereo_keypoints
from vision_submaps.frontend.stereo import StereoFrontend

from .test_stereo import CAM, rendered_pair


def test_keypoints_of_a_plane_have_its_disparity() -> None:
    """A fronto-parallel textured plane 2 m away: the keypoint pairs at disparity f b / 2 (when written: 561
    pairs, median error 0.14 px, 95 % within 1.5 px and 99 % within 3 px; ORB's coarser pyramid levels place
    corners on a 1.2^k pixel grid)."""
    left, right, _ = rendered_pair(seed=3, depth_m=2.0)
    kp = stereo_keypoints(
        left, right, KeypointConfig(), row_tol_px=2.0, min_disparity_px=1.0, max_disparity_px=192.0
    )
    truth = CAM.focal_px * CAM.baseline_m / 2.0
    disparity = kp.z_px[:, 0] - kp.z_px[:, 2]
    assert len(kp) >= 100 and kp.descriptor.shape == (len(kp), 32) and kp.descriptor.dtype == np.uint8
    assert np.median(np.abs(disparity - truth)) < 0.5
    assert np.mean(np.abs(disparity - truth) < 1.5) >= 0.9
    assert np.mean(np.abs(disparity - truth) < 3.0) >= 0.98


def test_front_end_adds_keypoints_after_a_pair_with_few_landmarks() -> None:
    """Keypoints are computed for a pair only when the previous pair gave fewer than below_landmarks."""
    left, right, _ = rendered_pair(seed=4)
    flat = np.full_like(left, 128)
    cfg = StereoConfig(parallel_detect=False)
    with StereoFrontend(CAM, cfg) as fe:
        first = fe.process(flat, flat)  # no landmarks: the next pair gets keypoints
        assert first.keypoints is None and len(first.landmarks) == 0 and fe.keypoints_next
        second = fe.process(left, right)
        assert second.keypoints is not None and len(second.keypoints) >= 100
    never = StereoConfig(parallel_detect=False, keypoints=KeypointConfig(below_landmarks=0))
    with StereoFrontend(CAM, never) as fe:
        fe.process(flat, flat)
        assert fe.process(left, right).keypoints is None


@pytest.mark.parametrize(
    "kwargs", [{"below_landmarks": -1}, {"n_features": 5}, {"ratio": 0.0}, {"max_hamming": 0}]
)
def test_bad_keypoint_settings_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match="keypoint config"):
        KeypointConfig(**kwargs)


def _brute_force_row_matches(
    pl: np.ndarray, pr: np.ndarray, dl: np.ndarray, dr: np.ndarray, cfg: KeypointConfig, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """The reference: OpenCV's brute-force k = 2 Hamming matcher under the candidate mask, then the ratio test."""
    disparity = pl[:, 0, None] - pr[None, :, 0]
    allowed = (np.abs(pl[:, 1, None] - pr[None, :, 1]) <= tol) & (disparity >= 1.0) & (disparity <= 192.0)
    matches = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(dl, dr, k=2, mask=allowed.astype(np.uint8))
    il, ir = [], []
    for m in matches:
        if not m or m[0].distance > cfg.max_hamming:
            continue
        if len(m) == 1 or m[0].distance < cfg.ratio * m[1].distance:
            il.append(m[0].queryIdx)
            ir.append(m[0].trainIdx)
    return np.asarray(il, dtype=np.intp), np.asarray(ir, dtype=np.intp)


@pytest.mark.parametrize("seed,depth_m", [(3, 2.0), (4, 5.0), (5, 1.2)])
def test_row_matches_equal_the_brute_force_matcher(seed: int, depth_m: float) -> None:
    """The band search gives exactly the matches of the brute-force matcher with the candidate mask, on
    rendered pairs and on descriptors built to tie (equal distances, one and two candidates)."""
    left, right, _ = rendered_pair(seed=seed, depth_m=depth_m)
    cfg = KeypointConfig()
    orb = cv2.ORB_create(nfeatures=cfg.n_features, fastThreshold=cfg.fast_threshold)
    kl, dl = orb.detectAndCompute(left, None)
    kr, dr = orb.detectAndCompute(right, None)
    pl, pr = (cv2.KeyPoint_convert(k).astype(np.float64) for k in (kl, kr))
    got = row_matches(pl, pr, dl, dr, cfg, 2.0, 1.0, 192.0)
    want = _brute_force_row_matches(pl, pr, dl, dr, cfg, 2.0)
    assert want[0].size >= 100
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    # Ties and lone candidates: 40 left corners on 8 rows, right corners 10 px to their left, with descriptors
    # drawn from 4 values so that equal distances are common; some rows have one candidate only.
    rng = np.random.default_rng(seed)
    pl = np.column_stack([rng.uniform(200, 600, 40), rng.integers(0, 8, 40) * 10.0])
    pr = np.concatenate([pl[:30] - [10.0, 0.0], [[0.0, 500.0]]])
    pr[::7, 1] += 1.5  # within the row tolerance
    palette = rng.integers(0, 256, (4, 32), dtype=np.uint8)
    dl, dr = palette[rng.integers(0, 4, 40)], palette[rng.integers(0, 4, len(pr))]
    loose = KeypointConfig(max_hamming=256)
    got = row_matches(pl, pr, dl, dr, loose, 2.0, 1.0, 192.0)
    want = _brute_force_row_matches(pl, pr, dl, dr, loose, 2.0)
    assert want[0].size >= 10  # some matches pass, so the comparison is not of two empty sets
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
