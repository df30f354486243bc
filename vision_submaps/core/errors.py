"""The project's exception hierarchy.

Every error a user can cause (a bad file, a bad parameter, a sequence that cannot be read) is raised as a
subclass of :class:`VisionSubmapsError` with a message that names what and where. The CLI turns these into
one line on stderr and exit code 1.
"""

from __future__ import annotations

from pathlib import Path


class VisionSubmapsError(Exception):
    """Base class of all errors raised on purpose by the package."""


class InputError(VisionSubmapsError):
    """A file or folder given by the user is missing, unreadable or malformed.

    Args:
        path: the offending file or folder.
        problem: what is wrong with it, as a short sentence fragment.
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self) -> tuple[type, tuple[Path, str]]:
        # Rebuilt from (path, problem), so the error crosses process boundaries (a render worker's error)
        return type(self), (self.path, self.problem)


class CalibrationError(InputError):
    """A rig calibration is malformed or physically impossible (zero baseline, non-finite values, ...)."""


class SequenceError(InputError):
    """A stereo sequence cannot be read (unknown layout, missing or mismatched frames, ...)."""


class ConfigError(VisionSubmapsError):
    """A configuration value or key is invalid (unknown key, out-of-range value)."""


class OutputError(InputError):
    """An output location cannot be used (exists without --overwrite, not writable)."""
