"""The types every layout reader builds, and the reader that streams their frames.

A :class:`Sequence` holds the rig, the paired :class:`FrameRef` list and (optionally) the
:class:`GroundTruth` of a sequence on disk; iterating it yields rectified :class:`StereoFrame` pairs loaded
lazily by a :class:`FrameReader`, one pair at a time (memory does not grow with the sequence length; at most
one pair is read ahead).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import InputError, SequenceError
from vision_submaps.core.formats import read_image

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GroundTruth:
    """Ground-truth poses of the left camera (for evaluation only).

    Attributes:
        timestamps_s: (M,) seconds, on the sequence's clock.
        T_world_cam: (M, 4, 4) left-camera poses (raw left camera frame) in the ground truth's world frame.
        source: the file they came from.
    """

    timestamps_s: NDArray[np.float64]
    T_world_cam: NDArray[np.float64]
    source: Path


@dataclass(frozen=True)
class FrameRef:
    """Where one stereo pair lives on disk (no pixels loaded)."""

    index: int  # position in the sequence after pairing, 0-based
    timestamp_s: float  # seconds
    left_path: Path
    right_path: Path


@dataclass(frozen=True)
class StereoFrame:
    """One rectified stereo pair.

    Attributes:
        index: 0-based frame index in the sequence.
        timestamp_s: seconds.
        left: (H, W) uint8 rectified left image.
        right: (H, W) uint8 rectified right image.
        left_path: source file of the left image.
        right_path: source file of the right image.
    """

    index: int
    timestamp_s: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    left_path: Path
    right_path: Path


@dataclass
class Sequence:
    """A stereo sequence on disk: its rig, its frame list and (optionally) ground truth.

    Iterating yields :class:`StereoFrame` objects with rectified grey images, loaded lazily.

    Attributes:
        path: the sequence folder.
        layout: one of :data:`~vision_submaps.datasets.sequence.LAYOUTS`.
        rig: the calibration of the raw images.
        frames: the paired frames, in time order.
        groundtruth: left-camera poses, or None.
        skipped: human-readable notes on frames dropped while pairing (missing partner or file).
        name: a short name for reports.
        skip_unreadable: when True an unreadable image is skipped with a warning instead of raising.
    """

    path: Path
    layout: str
    rig: StereoRig
    frames: list[FrameRef]
    groundtruth: GroundTruth | None = None
    skipped: list[str] = field(default_factory=list)
    name: str = ""
    skip_unreadable: bool = False

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def rectified_rig(self) -> StereoRig:
        """The rig of the rectified frames this sequence yields."""
        return self.rig.rectified_rig()

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.rig.image_size

    @property
    def rate_hz(self) -> float:
        """Median frame rate from the timestamps (nan with fewer than two frames)."""
        if len(self.frames) < 2:
            return math.nan
        dt = np.diff([f.timestamp_s for f in self.frames])
        return float(1.0 / np.median(dt))

    def load(self, ref: FrameRef) -> StereoFrame:
        """Read and rectify one pair.

        Raises:
            InputError: an image is missing or unreadable.
            SequenceError: the two images differ in size or do not match the rig.
        """
        left = read_image(ref.left_path)
        right = read_image(ref.right_path)
        if left.shape != right.shape:
            raise SequenceError(
                ref.right_path,
                f"size {right.shape[1]}x{right.shape[0]} differs from the left image's {left.shape[1]}x{left.shape[0]} "
                f"({ref.left_path.name})",
            )
        w, h = self.rig.image_size
        if left.shape[1] != w or left.shape[0] != h:
            raise SequenceError(
                ref.left_path,
                f"image is {left.shape[1]}x{left.shape[0]} but the rig ({self.rig.source}) is {w}x{h}",
            )
        left_r, right_r = self.rig.rectify_pair(left, right)
        return StereoFrame(ref.index, ref.timestamp_s, left_r, right_r, ref.left_path, ref.right_path)

    def __iter__(self) -> Iterator[StereoFrame]:
        return self.iter_from(0)

    def iter_from(self, start: int, prefetch: bool = False) -> Iterator[StereoFrame]:
        """Frames from index ``start`` on (used to resume an interrupted run).

        Args:
            start: first frame index.
            prefetch: read and rectify the next pair in a background thread while the caller works on the
                current one (OpenCV releases the GIL while decoding and remapping). At most one pair is held
                in advance, so memory stays bounded. A caller that wants to choose when the next read runs uses
                :meth:`reader` instead.
        """
        with self.reader(start, background=prefetch) as reader:
            for frame in reader:
                reader.read_ahead()
                yield frame

    def reader(self, start: int = 0, background: bool = True) -> FrameReader:
        """A :class:`FrameReader` over the frames from index ``start`` on (use it as a context manager)."""
        return FrameReader(self, start, background)

    def _load_or_skip(self, ref: FrameRef) -> StereoFrame | None:
        try:
            return self.load(ref)
        except InputError as exc:
            if not self.skip_unreadable:
                raise
            log.warning("skipping frame %d: %s", ref.index, exc)
            return None


class FrameReader:
    """The frames of a sequence from one index on, with a read-ahead of the next pair that the caller starts.

    Iterating yields the frames in order (unreadable ones skipped or raised as the sequence says). After
    :meth:`read_ahead`, the next pair is read and rectified in a background thread (OpenCV releases the GIL while
    decoding and remapping) and the next step waits for it; without it the next step reads the pair itself.
    A caller whose own work is multi-threaded calls :meth:`read_ahead` when it enters a single-threaded phase,
    so that the read runs on an idle core instead of competing with that work. At most one pair is held in
    advance, so memory stays bounded.

    Args:
        seq: the sequence.
        start: first frame index.
        background: False reads every pair in the calling thread (:meth:`read_ahead` does nothing).
    """

    def __init__(self, seq: Sequence, start: int = 0, background: bool = True) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._seq = seq
        self._refs = seq.frames[start:]
        self._next = 0  # position in _refs of the next pair to yield
        self._pending: Future[StereoFrame | None] | None = None
        self._pool = ThreadPoolExecutor(max_workers=1) if background else None

    def __enter__(self) -> FrameReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the background thread (waits for a read in progress)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def read_ahead(self, then: Callable[[StereoFrame], object] | None = None) -> None:
        """Start reading the next pair in the background (no-op at the end or when one is already pending).

        Args:
            then: called with the pair in the background thread once it is read (the runner starts the next
                pair's right-image detection this way); its errors are raised when the pair is asked for.
        """
        if self._pool is not None and self._pending is None and self._next < len(self._refs):
            ref = self._refs[self._next]

            def load() -> StereoFrame | None:
                frame = self._seq._load_or_skip(ref)
                if frame is not None and then is not None:
                    then(frame)
                return frame

            self._pending = self._pool.submit(load)

    def __iter__(self) -> Iterator[StereoFrame]:
        while self._next < len(self._refs):
            pending, self._pending = self._pending, None
            ref = self._refs[self._next]
            self._next += 1
            frame = pending.result() if pending is not None else self._seq._load_or_skip(ref)
            if frame is not None:
                yield frame
