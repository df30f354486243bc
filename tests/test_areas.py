"""New-area detection on seeded covisibility streams (perfect data association)."""

from __future__ import annotations

import numpy as np
import pytest

from vision_submaps.areas import AreaConfig, make_area_detector
from vision_submaps.errors import ConfigError
from vision_submaps.synthetic.streams import Stream, make_stream


def _run(case: str, detector: str) -> tuple[list[int], Stream]:
    s = make_stream(case, seed=0)
    det = make_area_detector(AreaConfig(detector=detector))
    splits = [f for f in range(len(s)) if det.update(**s.frame_inputs(f)).split]
    return splits, s


def test_config_rejects_unknown_keys_and_detectors() -> None:
    with pytest.raises(ConfigError, match="bogus"):
        AreaConfig.from_dict({"bogus": 1})
    with pytest.raises(ConfigError):
        AreaConfig(detector="nope")
    assert AreaConfig.from_dict({"ncut_max": 0.2, "spectral": {"seed": 3}}).spectral.seed == 3


def test_static_camera_never_splits() -> None:
    for det in ("paper", "default"):
        splits, _ = _run("static", det)
        assert splits == []


@pytest.mark.slow
def test_default_detector_never_splits_in_single_room() -> None:
    splits, _ = _run("single_room", "default")
    assert splits == []


@pytest.mark.slow
def test_default_detector_splits_after_the_doorway() -> None:
    splits, s = _run("room_corridor", "default")
    t = s.transitions[0][0]
    assert splits, "no split detected"
    first = splits[0]
    travelled = s.travelled_m[first] - s.travelled_m[t]
    # After the crossing (never before it), within 1.5 m of travel.
    assert 0.0 <= travelled <= 1.5


@pytest.mark.slow
def test_paper_detector_splits_inside_the_room() -> None:
    # Documents the paper rule's known failure with perfect association: splits before the doorway.
    splits, s = _run("room_corridor", "paper")
    assert any(f < s.transitions[0][0] for f in splits)


def test_decision_fields_and_restart() -> None:
    s = make_stream("room_corridor", seed=1)
    det = make_area_detector(AreaConfig(detector="paper"))
    for f in range(len(s)):
        d = det.update(**s.frame_inputs(f))
        if d.split:
            assert d.new_map_ids.size >= 10 and d.closed_map_ids.size >= 10
            assert np.intersect1d(d.new_map_ids, d.closed_map_ids).size == 0
            assert np.isfinite(d.ncut) and d.ncut <= 0.3 and d.lambda2 <= 0.25
            assert set(det.graph.node_ids().tolist()) <= set(d.new_map_ids.tolist())
            break
    else:
        pytest.fail("paper detector never split")
