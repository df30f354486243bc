"""Corner keypoints of a stereo pair: matched along the rows at the right disparity."""

from __future__ import annotations

import numpy as np
import pytest

from vision_submaps.core.errors import ConfigError
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.keypoints import KeypointConfig, stereo_keypoints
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
