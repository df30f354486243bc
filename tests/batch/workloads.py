"""Small module-level functions for the engine's tests: importable by the workers of a spawned pool."""

from __future__ import annotations

import os
import signal
from pathlib import Path


def square(x: int) -> int:
    """``x * x``."""
    return x * x


def fail_on_one(x: int) -> int:
    """``x``, or ValueError for 1."""
    if x == 1:
        raise ValueError("one is refused")
    return x


def die_on_one(x: int, marks: str, deaths: int) -> int:
    """``x``; for 1, the process kills itself the first ``deaths`` times (counted by files in ``marks``)."""
    if x == 1:
        folder = Path(marks)
        done = len(list(folder.iterdir()))
        if done < deaths:
            (folder / str(done)).touch()
            os.kill(os.getpid(), signal.SIGKILL)
    return x
