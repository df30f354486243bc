"""The area detection config: unknown keys and detectors, the persistence scaled to the frame rate."""

from __future__ import annotations

import pytest

from vision_submaps.areas.config import AreaConfig
from vision_submaps.areas.registry import make_area_detector
from vision_submaps.core.config import from_dict
from vision_submaps.core.errors import ConfigError


def test_config_rejects_unknown_keys_and_detectors() -> None:
    with pytest.raises(ConfigError, match="bogus"):
        from_dict(AreaConfig, {"bogus": 1})
    with pytest.raises(ConfigError):
        AreaConfig(detector="nope")
    assert (
        from_dict(AreaConfig, {"ncut_max": 0.2, "spectral": {"experimental": {"seed": 3}}}).spectral.seed == 3
    )


def test_persistence_covers_the_same_time_at_any_frame_rate() -> None:
    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.run.pipeline import Pipeline, PipelineConfig

    cfg = AreaConfig()
    assert cfg.persist_runs == 12
    assert cfg.at_rate(20.0) == cfg
    assert cfg.at_rate(10.0).persist_runs == 6
    assert cfg.at_rate(30.0).persist_runs == 18 and cfg.at_rate(15.0).persist_runs == 9
    assert cfg.at_rate(5.0).persist_runs == 6  # never fewer than PERSIST_MIN_RUNS ...
    assert AreaConfig(persist_runs=4).at_rate(40.0).persist_runs == 4  # ... nor than asked
    assert cfg.at_rate(float("nan")) == cfg
    with pytest.raises(ConfigError, match="'persist_rate_hz' was removed: persist_runs is counted at 20 Hz"):
        from_dict(AreaConfig, {"persist_rate_hz": 10.0})
    # The pipeline builds its detector for the sequence's rate; the configuration it records stays as given.
    rig = StereoRig.rectified(640, 480, focal_px=400.0, baseline_m=0.12)
    pipe = Pipeline(rig, PipelineConfig(), rate_hz=10.0)
    assert pipe.detector.config.persist_runs == 6 and pipe.cfg.areas.persist_runs == 12
    assert Pipeline(rig, PipelineConfig()).detector.config.persist_runs == 12


def test_the_config_accepts_exactly_the_registered_detectors() -> None:
    from vision_submaps.areas.config import DETECTOR_NAMES
    from vision_submaps.areas.registry import detector_names

    assert set(detector_names()) == DETECTOR_NAMES
    for name in detector_names():
        assert make_area_detector(AreaConfig(detector=name)).config.detector == name


def test_the_doorway_settings_moved_into_their_section() -> None:
    assert from_dict(AreaConfig, {"doorway": {"max_width_m": 1.4}}).doorway.max_width_m == 1.4
    with pytest.raises(
        ConfigError, match="'doorway_max_width_m' has moved: it is now areas.doorway.max_width_m"
    ):
        from_dict(AreaConfig, {"doorway_max_width_m": 1.4})
    with pytest.raises(
        ConfigError, match="'experimental.doorway_span_m' has moved: it is now areas.doorway.span_m"
    ):
        from_dict(AreaConfig, {"experimental": {"doorway_span_m": 1.0}})
