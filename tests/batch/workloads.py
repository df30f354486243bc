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


#: Which item waits for which in the tests of ``Engine.map(after=...)``: 1 and 2 wait for 0, 4 for 3.
WAITS: list[int | None] = [None, 0, 0, None, 3]


def logged(x: int, folder: str) -> int:
    """``x``, its start and end times written to ``folder/<x>.start`` and ``<x>.end`` (ns); 0 takes 0.3 s,
    3 raises ValueError."""
    import time

    Path(folder, f"{x}.start").write_text(str(time.time_ns()))
    try:
        time.sleep(0.3 if x == 0 else 0.05)
        if x == 3:
            raise ValueError("three is refused")
        return x
    finally:
        Path(folder, f"{x}.end").write_text(str(time.time_ns()))


def check_waits(folder: Path, waits: list[int | None]) -> None:
    """Every item of :func:`logged` that waited started after the end of the item it waited for."""
    for i, j in enumerate(waits):
        if j is not None:
            start = int((folder / f"{i}.start").read_text())
            assert start >= int((folder / f"{j}.end").read_text()), (i, j)
