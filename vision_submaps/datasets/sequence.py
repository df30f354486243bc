"""Stereo sequence readers behind one entry point, :func:`open_sequence`, which detects the layout.

Supported layouts (see ``sequences/README.md``): EuRoC/ASL, KITTI odometry, and the project's own layout.
Frames are streamed one pair at a time (memory does not grow with the sequence length); left and right images
are paired by timestamp, and a frame without its partner is reported once and skipped, never mis-paired. Raw
rigs are rectified on the fly, so every :class:`~vision_submaps.datasets.base.StereoFrame` holds a rectified
pair described by ``Sequence.rectified_rig``.

Each layout has its own reader module (:mod:`~vision_submaps.datasets.euroc`,
:mod:`~vision_submaps.datasets.kitti`, :mod:`~vision_submaps.datasets.project`); the types they build are in
:mod:`~vision_submaps.datasets.base`.

Ground truth, when present, is exposed as :attr:`Sequence.groundtruth` for evaluation and tests. The pipeline
never reads it.
"""

from __future__ import annotations

import logging
from pathlib import Path

from vision_submaps.core.errors import SequenceError
from vision_submaps.datasets.base import Sequence
from vision_submaps.datasets.euroc import open_euroc
from vision_submaps.datasets.kitti import open_kitti
from vision_submaps.datasets.project import open_project

log = logging.getLogger(__name__)


LAYOUTS = ("euroc", "kitti", "vision_submaps")
_LAYOUT_HELP = (
    "EuRoC/ASL (mav0/cam0/data.csv, mav0/cam1/data.csv), KITTI odometry (image_0/, image_1/, times.txt, calib.txt), "
    "vision_submaps (sequence.yaml, rig.yaml, frames.csv)"
)


def detect_layout(path: Path) -> str:
    """The layout of a sequence folder, or raise :class:`SequenceError` listing the supported ones."""
    if not path.exists():
        raise SequenceError(path, "folder not found")
    if not path.is_dir():
        raise SequenceError(path, "not a folder")
    if (path / "sequence.yaml").is_file():
        return "vision_submaps"
    if (path / "mav0" / "cam0").is_dir() or (path / "cam0" / "data.csv").is_file():
        return "euroc"
    if (path / "image_0").is_dir() and (path / "times.txt").is_file():
        return "kitti"
    raise SequenceError(path, f"unknown sequence layout; supported: {_LAYOUT_HELP}")


def open_sequence(path: str | Path, skip_unreadable: bool = False) -> Sequence:
    """Open a stereo sequence, detecting its layout.

    Args:
        path: the sequence folder (for EuRoC, the folder holding ``mav0``, or ``mav0`` itself).
        skip_unreadable: skip unreadable images with a warning instead of failing on them.

    Raises:
        SequenceError: unknown layout, no usable frames, or inconsistent files.
        CalibrationError: the calibration is malformed.
    """
    path = Path(path)
    layout = detect_layout(path)
    reader = {"euroc": open_euroc, "kitti": open_kitti, "vision_submaps": open_project}[layout]
    seq = reader(path)
    seq.skip_unreadable = skip_unreadable
    if not seq.frames:
        raise SequenceError(path, "no stereo pairs found" + (f" ({seq.skipped[0]})" if seq.skipped else ""))
    for note in seq.skipped:
        log.warning("%s", note)
    return seq
