"""`vision-submaps info` and `rectify` from the command line: output, help, one-line errors and exit codes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import typer
from typer.testing import CliRunner

from vision_submaps.cli import app

from .test_sequence import make_project_sequence

runner = CliRunner()


def test_help_on_every_command() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    commands = sorted(typer.main.get_command(app).commands)  # type: ignore[attr-defined]
    assert "info" in commands and "rectify" in commands
    for name in commands:
        sub = runner.invoke(app, [name, "--help"])
        assert sub.exit_code == 0, name
        assert "Usage" in sub.output


def test_info_and_rectify(tmp_path: Path) -> None:
    seq = make_project_sequence(tmp_path / "seq")
    result = runner.invoke(app, ["info", str(seq)])
    assert result.exit_code == 0, result.output
    assert "vision_submaps" in result.output and "160x120" in result.output and "0.1000 m" in result.output
    result = runner.invoke(app, ["rectify", str(seq), "--out", str(tmp_path / "copy")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "copy" / "frames.csv").is_file() and (tmp_path / "copy" / "rig.yaml").is_file()
    again = runner.invoke(app, ["rectify", str(seq), "--out", str(tmp_path / "copy")])
    assert again.exit_code == 1 and "exists" in again.output


def test_errors_are_one_line_with_exit_code_1(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "vision_submaps", "info", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 1
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "missing" in lines[0] and "not found" in lines[0]
    assert "Traceback" not in proc.stderr
    debug = subprocess.run(
        [sys.executable, "-m", "vision_submaps", "--debug", "info", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
    )
    assert debug.returncode != 0 and "Traceback" in debug.stderr
