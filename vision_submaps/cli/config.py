"""``vision-submaps config``: the configuration of a run, as commented YAML."""

from __future__ import annotations

from pathlib import Path

import typer

from vision_submaps.core.config import config_yaml, count_settings, load_config
from vision_submaps.core.errors import ConfigError
from vision_submaps.run.pipeline import PipelineConfig

from .app import app, console, handle_errors


@app.command("config")
@handle_errors
def config_cmd(
    defaults: bool = typer.Option(False, "--defaults", help="Print the default configuration."),
    config: Path = typer.Option(
        None, "--config", help="A configuration file (YAML/JSON) to check and print."
    ),
    set_: list[str] = typer.Option([], "--set", help="Override a setting, section.key=value (repeatable)."),
) -> None:
    """Print a run's configuration as commented YAML (a file that `run --config` reads back).

    With --defaults, the defaults; with --config and/or --set, that configuration, checked. Each stage's
    experimental settings (alternatives and ablations no default uses, solver internals) come last in its
    section, under `experimental:`.
    """
    if not (defaults or config or set_):
        raise ConfigError("config: give --defaults, or --config FILE and/or --set section.key=value")
    cfg = load_config(PipelineConfig, config, set_)
    n_main, n_exp = count_settings(cfg, experimental=False), count_settings(cfg, experimental=True)
    header = (
        f"# vision_submaps run configuration: {n_main} settings, and {n_exp} experimental ones\n"
        "# (sections: frontend, mapping, areas, run; see docs/results.md)\n"
    )
    console.print(header + config_yaml(cfg), markup=False, highlight=False, soft_wrap=True)
