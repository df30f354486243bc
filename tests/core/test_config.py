"""Configuration loading: nested sections, type conversion of overrides, unknown keys named."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from vision_submaps.core.config import load_config, to_dict
from vision_submaps.core.errors import ConfigError, InputError


@dataclass(frozen=True)
class Inner:
    ncut_max: float = 0.3  # threshold
    detector: str = "default"  # name
    every: int = 1  # frames


@dataclass(frozen=True)
class Outer:
    areas: Inner = field(default_factory=Inner)
    seed: int = 0
    flag: bool = False
    size: tuple[int, int] = (640, 480)
    limit: int | None = None


def test_defaults_file_and_overrides(tmp_path: Path) -> None:
    assert load_config(Outer) == Outer()
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text("areas:\n  ncut_max: 0.25\nseed: 3\n")
    cfg = load_config(Outer, cfg_file, ["areas.detector=paper", "flag=true", "size=[320, 240]", "limit=7"])
    assert cfg.areas == Inner(0.25, "paper", 1)
    assert cfg.seed == 3 and cfg.flag is True and cfg.size == (320, 240) and cfg.limit == 7
    assert to_dict(cfg)["areas"]["ncut_max"] == 0.25


def test_unknown_keys_and_bad_values_are_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"unknown configuration key 'areas.ncut' .*ncut_max"):
        load_config(Outer, None, ["areas.ncut=0.2"])
    with pytest.raises(ConfigError, match=r"areas.every: expected an integer"):
        load_config(Outer, None, ["areas.every=1.5"])
    with pytest.raises(ConfigError, match="section.key=value"):
        load_config(Outer, None, ["seed"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("- a list\n")
    with pytest.raises(InputError, match="mapping"):
        load_config(Outer, bad)
    with pytest.raises(InputError, match="not found"):
        load_config(Outer, tmp_path / "none.yaml")


def test_a_partial_nested_section_keeps_the_fields_own_defaults() -> None:
    """``frontend.sparse_regions`` defaults to a RegionConfig other than ``RegionConfig()``; overriding one of its keys
    keeps the others (delta 3, max variation 0.5), and the plain ``regions`` section keeps the class defaults."""
    from vision_submaps.core.config import load_config
    from vision_submaps.run.pipeline import PipelineConfig

    cfg = load_config(
        PipelineConfig, None, ["frontend.sparse_regions.min_contrast=5", "frontend.regions.mser_delta=4"]
    )
    sparse = cfg.frontend.sparse_regions
    assert (sparse.mser_delta, sparse.mser_max_variation, sparse.min_contrast) == (3, 0.5, 5.0)
    assert (cfg.frontend.regions.mser_delta, cfg.frontend.regions.mser_max_variation) == (4, 0.25)


def test_input_errors_survive_pickling() -> None:
    """Errors raised in worker processes reach the caller as themselves, with their path and problem."""
    import pickle

    from vision_submaps.core.errors import CalibrationError, OutputError, SequenceError

    for cls in (InputError, CalibrationError, SequenceError, OutputError):
        err = pickle.loads(pickle.dumps(cls(Path("/data/x.png"), "cannot be read")))
        assert type(err) is cls and err.path == Path("/data/x.png") and err.problem == "cannot be read"
        assert str(err) == "/data/x.png: cannot be read"
