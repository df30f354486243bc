"""``vision-submaps config``: the printed configuration reads back, old and experimental keys are named."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vision_submaps.cli import app
from vision_submaps.core.config import config_yaml, count_settings, load_config, to_dict
from vision_submaps.core.errors import ConfigError
from vision_submaps.run.pipeline import PipelineConfig


def test_defaults_print_as_commented_yaml_that_reads_back(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["config", "--defaults"])
    assert result.exit_code == 0, result.output
    text = result.output
    cfg = PipelineConfig()
    n_main, n_exp = count_settings(cfg, experimental=False), count_settings(cfg, experimental=True)
    assert text.startswith(
        f"# vision_submaps run configuration: {n_main} settings, and {n_exp} experimental ones"
    )
    top = [line.split(":")[0] for line in text.splitlines() if line and not line.startswith((" ", "#"))]
    assert top == ["frontend", "mapping", "areas", "run"]  # the YAML sections are the stages
    assert "  ncut_max: 0.3  # Eq. (8) Ncut_min: largest accepted normalized cut" in text
    path = tmp_path / "defaults.yaml"
    path.write_text(text)
    assert load_config(PipelineConfig, path) == PipelineConfig()


def test_at_most_half_of_the_settings_are_outside_experimental() -> None:
    cfg = PipelineConfig()
    total = count_settings(cfg)
    assert count_settings(cfg, experimental=False) + count_settings(cfg, experimental=True) == total
    assert count_settings(cfg, experimental=False) <= 96  # at most half of the 192 settings counted before


def test_a_changed_configuration_prints_and_reads_back(tmp_path: Path) -> None:
    cfg = load_config(PipelineConfig, None, ["areas.ncut_max=0.25", "areas.experimental.max_depth=2"])
    assert (cfg.areas.ncut_max, cfg.areas.max_depth) == (0.25, 2)
    path = tmp_path / "c.yaml"
    path.write_text(config_yaml(cfg))
    assert load_config(PipelineConfig, path) == cfg
    assert to_dict(cfg)["areas"]["experimental"]["max_depth"] == 2


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("stereo.ratio=0.8", "configuration key 'stereo' has moved: it is now frontend"),
        ("method=fixed_size", "it is now areas.detector"),
        ("areas.max_depth=2", "'areas.max_depth' is an experimental setting: write it as 'areas.experimental.max_depth'"),
        ("areas.experimental.crossing_dips=2", "'areas.experimental.crossing_dips' was removed"),
        ("areas.experimental.ncut_max=0.2", "unknown configuration key 'areas.experimental.ncut_max'"),
    ],
)  # fmt: skip
def test_old_and_misplaced_keys_are_named(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_config(PipelineConfig, None, [override])
    result = CliRunner().invoke(app, ["config", "--set", override])
    assert result.exit_code == 1 and message in result.output


def test_config_without_a_source_is_an_error() -> None:
    result = CliRunner().invoke(app, ["config"])
    assert result.exit_code == 1 and "--defaults" in result.output
