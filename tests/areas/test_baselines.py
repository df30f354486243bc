"""Baseline partitioners (fixed_size, frame_spectral) on seeded inputs."""

from __future__ import annotations

import numpy as np

from vision_submaps.areas.baselines import make_baseline
from vision_submaps.areas.config import AreaConfig, BaselineConfig
from vision_submaps.areas.inputs import AreaInput
from vision_submaps.synthetic.streams import make_stream


def test_fixed_size_splits_every_n_landmarks() -> None:
    det = make_baseline("fixed_size", AreaConfig(), BaselineConfig(fixed_size_landmarks=50))
    ids = np.arange(1000, dtype=np.int64) * 7 + 3
    pts = np.zeros((1000, 3))
    splits = []
    live = np.zeros(0, dtype=np.int64)  # the active local map's landmarks, as the mapper would hold them
    for f in range(100):
        now = ids[10 * f : 10 * f + 10]  # ten new landmarks a frame
        live = np.union1d(live, now)
        d = det.update(AreaInput(f, now, live, pts[: live.size], np.zeros(3)))
        if d.split:
            splits.append(f)
            view = ids[max(0, 10 * f - 20) : 10 * f + 10]  # the last three frames' landmarks are carried over
            assert set(d.new_map_ids.tolist()) == set(view.tolist())
            assert np.intersect1d(d.new_map_ids, d.closed_map_ids).size == 0
            live = d.new_map_ids
    # 50 landmarks gained every 5 frames (the first frame brings 10; a new map starts with the 10 carried).
    assert splits == list(range(4, 100, 5))


def test_frame_spectral_never_splits_a_static_camera() -> None:
    s = make_stream("static", seed=0)
    det = make_baseline("frame_spectral", AreaConfig(), BaselineConfig())
    assert not any(det.update(AreaInput(**s.frame_inputs(f))).split for f in range(len(s)))
