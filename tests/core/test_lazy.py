"""The command line imports the heavy libraries only in the commands that use them."""

from __future__ import annotations

import subprocess
import sys

import pytest

import vision_submaps.run as run_package


def test_the_command_line_starts_without_the_heavy_libraries() -> None:
    """``import vision_submaps.cli`` (every command's start) loads no plotting, learning or statistics library:
    together they took 1-2 s of every command's start."""
    heavy = ("matplotlib", "sklearn", "scipy.stats", "torch", "kornia", "distributed")
    code = f"import sys, vision_submaps.cli; print(','.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_package_names_are_imported_on_first_use() -> None:
    """``vision_submaps.run`` loads its runner only when a name of it is asked for; unknown names fail."""
    code = (
        "import sys, vision_submaps.run as r; a = 'vision_submaps.run.runner' in sys.modules; "
        "f = r.run_sequence; b = 'vision_submaps.run.runner' in sys.modules; print(a, b, f.__module__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True", "vision_submaps.run.runner"]
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        _ = run_package.nope  # type: ignore[attr-defined]
