"""The KITTI odometry layout: ``image_0/`` and ``image_1/`` paired by file name, ``times.txt``, ``calib.txt``.

Ground truth, when present, is ``poses.txt`` in the sequence folder or KITTI's ``poses/<sequence>.txt`` two
levels up: one row-major 3x4 left-camera pose per line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.dataset_rigs import read_kitti_rig
from vision_submaps.core.errors import SequenceError
from vision_submaps.core.formats import read_image
from vision_submaps.datasets.base import FrameRef, GroundTruth, Sequence


def open_kitti(path: Path) -> Sequence:
    """Read a KITTI odometry sequence (the folder holding ``image_0``, ``image_1`` and ``times.txt``)."""
    times_path = path / "times.txt"
    try:
        times = np.loadtxt(times_path, ndmin=1)
    except ValueError:
        raise SequenceError(times_path, "expected one timestamp in seconds per line") from None
    left = sorted((path / "image_0").glob("*.png"))
    right_dir = path / "image_1"
    if not right_dir.is_dir():
        raise SequenceError(right_dir, "right image folder image_1 not found")
    notes = []
    if len(left) != len(times):
        notes.append(
            f"{times_path}: {len(times)} timestamps but {len(left)} left images; using the first {min(len(left), len(times))}"
        )
    frames: list[FrameRef] = []
    missing = 0
    for lp, t in zip(left, times, strict=False):
        rp = right_dir / lp.name
        if not rp.is_file():
            missing += 1
            continue
        frames.append(FrameRef(len(frames), float(t), lp, rp))
    if missing:
        notes.append(f"{right_dir}: {missing} left image(s) without a right partner skipped")
    if not frames:
        raise SequenceError(path, "no stereo pairs in image_0/ and image_1/")
    first = read_image(frames[0].left_path)
    rig = read_kitti_rig(path / "calib.txt", (first.shape[1], first.shape[0]))
    gt = _read_kitti_groundtruth(path, times)
    return Sequence(path, "kitti", rig, frames, gt, notes, name=path.name)


def _read_kitti_groundtruth(path: Path, times: NDArray[np.float64]) -> GroundTruth | None:
    """Left-camera poses from ``poses.txt`` or ``../../poses/<name>.txt`` at the first timestamps, or None."""
    for cand in (path / "poses.txt", path.parent.parent / "poses" / f"{path.name}.txt"):
        if cand.is_file():
            try:
                rows = np.loadtxt(cand, ndmin=2)
            except ValueError:
                raise SequenceError(cand, "poses must be 12 numbers per line (row-major 3x4)") from None
            if rows.shape[1] != 12:
                raise SequenceError(cand, f"poses must be 12 numbers per line, got {rows.shape[1]}")
            n = min(len(rows), len(times))
            poses = np.tile(np.eye(4), (n, 1, 1))
            poses[:, :3, :] = rows[:n].reshape(n, 3, 4)
            return GroundTruth(np.asarray(times, dtype=np.float64)[:n], poses, cand)
    return None
