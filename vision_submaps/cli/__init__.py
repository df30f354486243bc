"""Command-line interface ``vision-submaps``: a thin layer over the library; each command lives in its module."""

from __future__ import annotations

from . import batch as _batch  # noqa: F401  (registers batch)
from . import calibrate as _calibrate  # noqa: F401  (registers calibrate, generate-boards)
from . import config as _config  # noqa: F401  (registers config)
from . import evaluate as _evaluate  # noqa: F401  (registers evaluate)
from . import generate as _generate  # noqa: F401  (registers generate)
from . import landmarks as _landmarks  # noqa: F401  (registers landmarks)
from . import run as _run  # noqa: F401  (registers run, compare, demo)
from . import sequences as _sequences  # noqa: F401  (registers info, rectify)
from .app import app


def main() -> None:
    """Console entry point."""
    app()


__all__ = ["app", "main"]
