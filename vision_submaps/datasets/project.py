"""The project's own layout: ``sequence.yaml``, ``rig.yaml``, ``frames.csv``, ``left/`` and ``right/``.

Reading it, writing it (:class:`SequenceWriter`, which stages the folder so an interrupted write never
looks complete) and building it from two folders of images (:func:`import_image_folders`). Ground truth, when
present, is ``groundtruth/poses.tum``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from vision_submaps.camera.any_rig import read_any_rig
from vision_submaps.camera.opencv_yaml import read_rig, write_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import SequenceError
from vision_submaps.core.formats import (
    StagedFolder,
    list_images,
    read_csv,
    read_image,
    read_tum,
    write_csv,
    write_image,
)
from vision_submaps.datasets.base import FrameRef, GroundTruth, Sequence

# ---------------------------------------------------------------------- reading


def read_sequence_yaml(path: Path) -> dict[str, object]:
    """Read and check ``sequence.yaml`` of the project layout."""
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SequenceError(path, f"not valid YAML ({exc})") from None
    if not isinstance(meta, dict) or meta.get("layout") != "vision_submaps":
        raise SequenceError(path, "expected a mapping with 'layout: vision_submaps'")
    return meta


def open_project(path: Path) -> Sequence:
    """Read a sequence in the project's layout (the folder holding ``sequence.yaml``)."""
    meta = read_sequence_yaml(path / "sequence.yaml")
    rig = read_rig(path / str(meta.get("rig", "rig.yaml")))
    rows = read_csv(path / "frames.csv", required=("frame", "timestamp_s", "left", "right"))
    frames: list[FrameRef] = []
    missing: list[Path] = []
    for k, row in enumerate(rows, start=2):
        try:
            t = float(row["timestamp_s"])
        except ValueError:
            raise SequenceError(
                path / "frames.csv", f"line {k}: timestamp_s '{row['timestamp_s']}' is not a number"
            ) from None
        lp, rp = path / row["left"], path / row["right"]
        if not lp.is_file() or not rp.is_file():
            missing.append(lp if not lp.is_file() else rp)
            continue
        frames.append(FrameRef(len(frames), t, lp, rp))
    notes = []
    if missing:
        notes.append(
            f"{path / 'frames.csv'}: {len(missing)} listed image file(s) do not exist and were skipped (first: {missing[0]})"
        )
    stamps = [f.timestamp_s for f in frames]
    if any(b <= a for a, b in zip(stamps, stamps[1:], strict=False)):
        raise SequenceError(path / "frames.csv", "timestamps are not strictly increasing")
    gt = None
    gt_path = path / "groundtruth" / "poses.tum"
    if gt_path.is_file():
        gt_times, gt_poses = read_tum(gt_path)
        gt = GroundTruth(gt_times, gt_poses, gt_path)
    return Sequence(path, "vision_submaps", rig, frames, gt, notes, name=str(meta.get("name", path.name)))


# ---------------------------------------------------------------------- writing


class SequenceWriter:
    """Write a sequence in the project's layout; the folder appears only when :meth:`close` succeeds.

    Frames are written into a hidden sibling folder (:class:`~vision_submaps.core.formats.StagedFolder`) that is
    renamed at the end, so an interrupted write never leaves a folder that looks complete; used as a context
    manager, a block that raises leaves nothing behind.

    Example:
        >>> with SequenceWriter(out, rig, name="copy") as w:  # doctest: +SKIP
        ...     for frame in seq:
        ...         w.add(frame.timestamp_s, frame.left, frame.right)

    Raises:
        OutputError: ``out_dir`` exists and ``overwrite`` is False, or cannot be written.
    """

    def __init__(
        self,
        out_dir: str | Path,
        rig: StereoRig,
        name: str = "",
        rate_hz: float | None = None,
        overwrite: bool = False,
        extra_meta: dict[str, object] | None = None,
    ) -> None:
        self.out_dir = Path(out_dir)
        self._stage = StagedFolder(self.out_dir, overwrite)
        (self.root / "left").mkdir()
        (self.root / "right").mkdir()
        self.rig = rig
        self.name = name or self.out_dir.name
        self.rate_hz = rate_hz
        self.extra_meta = extra_meta or {}
        self.rows: list[tuple[int, str, str, str]] = []

    @property
    def root(self) -> Path:
        """The folder being written (files for ``groundtruth/`` may be added here before :meth:`close`)."""
        return self._stage.path

    def add(self, timestamp_s: float, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> int:
        """Append one stereo pair; returns its frame index."""
        k = len(self.rows)
        name = f"{k:06d}.png"
        write_image(self.root / "left" / name, left)
        write_image(self.root / "right" / name, right)
        self.rows.append((k, f"{timestamp_s:.9f}", f"left/{name}", f"right/{name}"))
        return k

    def close(self) -> Path:
        """Write ``frames.csv``, ``rig.yaml`` and ``sequence.yaml`` and move the folder into place."""
        write_csv(self.root / "frames.csv", ("frame", "timestamp_s", "left", "right"), self.rows)
        write_rig(self.root / "rig.yaml", self.rig)
        meta: dict[str, object] = {
            "layout": "vision_submaps",
            "name": self.name,
            "rig": "rig.yaml",
            "rectified": bool(self.rig.is_rectified),
            "n_frames": len(self.rows),
        }
        if self.rate_hz is not None:
            meta["rate_hz"] = float(self.rate_hz)
        meta.update(self.extra_meta)
        (self.root / "sequence.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
        return self._stage.commit()

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self._stage.discard()


# ---------------------------------------------------------------------- importing two image folders


def import_image_folders(
    left_dir: str | Path,
    right_dir: str | Path,
    rig_path: str | Path,
    out_dir: str | Path,
    rate_hz: float = 20.0,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write a sequence in the project's layout from a folder of left and a folder of right images.

    The images of each folder are taken in file-name order and paired by position (``left_0001.png`` with
    ``right_0001.png``, or equal names); the two folders must hold the same number of images. Frame ``k`` gets
    the timestamp ``k / rate_hz``. The rig (any format :func:`vision_submaps.camera.any_rig.read_any_rig` reads,
    e.g. the file ``vision-submaps calibrate`` writes) is copied in; raw images with a raw rig give a sequence
    that ``run`` rectifies on the fly.

    Args:
        left_dir: folder of left images.
        right_dir: folder of right images.
        rig_path: the stereo rig of these images.
        out_dir: the sequence folder to write.
        rate_hz: frame rate, Hz.
        overwrite: replace ``out_dir`` if it exists.
        progress: called with (pairs written, total).

    Returns:
        The written folder.

    Raises:
        SequenceError: a folder is missing or empty, the counts differ, or an image does not fit the rig.
        CalibrationError: the rig cannot be read.
    """
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise SequenceError(Path(out_dir), f"the frame rate must be a positive number of Hz, got {rate_hz}")
    left, right = _list_image_pairs(Path(left_dir), Path(right_dir))
    first = read_image(left[0])
    rig = read_any_rig(rig_path, image_size=(first.shape[1], first.shape[0]))
    with SequenceWriter(out_dir, rig, rate_hz=rate_hz, overwrite=overwrite) as writer:
        for k, (lp, rp) in enumerate(zip(left, right, strict=True)):
            img_l, img_r = read_image(lp), read_image(rp)
            for path, img in ((lp, img_l), (rp, img_r)):
                problem = rig.image_size_problem(img.shape[1], img.shape[0])
                if problem is not None:
                    raise SequenceError(path, problem)
            writer.add(k / rate_hz, img_l, img_r)
            if progress is not None:
                progress(k + 1, len(left))
    return writer.out_dir


def _list_image_pairs(left_dir: Path, right_dir: Path) -> tuple[list[Path], list[Path]]:
    """The images of the two folders in file-name order, checked to be present and equally many."""
    folders = [left_dir, right_dir]
    images = []
    for folder in folders:
        if not folder.is_dir():
            raise SequenceError(folder, "folder not found")
        listed = list_images(folder)
        if not listed:
            raise SequenceError(folder, "no images in this folder")
        images.append(listed)
    left, right = images
    if len(left) != len(right):
        more = 0 if len(left) > len(right) else 1
        raise SequenceError(
            folders[more],
            f"{len(images[more])} images but {len(images[1 - more])} in {folders[1 - more]}: the two folders must "
            f"hold the same pairs (first extra file: {images[more][len(images[1 - more])].name})",
        )
    return left, right
