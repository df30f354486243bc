"""The frames a run processes: front-end results from the cache where they exist, rectified pairs otherwise.

The runner asks for the frames from where it starts (0, or the checkpoint's next frame on resume) to where it
stops. A frame carries its pair (None when the front-end cache serves it and no image is needed) and, when
the cache holds it, its front-end output. Pairs are read one ahead in the background, so that reading and
rectifying the next pair overlaps the later stages of the current one.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.formats import read_landmarks_npz, write_landmarks_npz
from vision_submaps.datasets import Sequence, StereoFrame

from .pipeline import FrontEndOutput


def _no_read_ahead() -> None:
    """No pair to read ahead (frames from the front-end cache)."""


@dataclass
class FrameInput:
    """One frame to process, before the pipeline has seen it.

    Attributes:
        index: frame index.
        timestamp_s: seconds.
        left: (H, W) uint8 rectified left image, or None when the frame comes from the cache alone.
        right: (H, W) uint8 rectified right image, or None likewise.
        frontend: the front-end output, when the cache holds it or once the front end has run.
        read_ahead: starts reading the next pair (called after the front end).
    """

    index: int
    timestamp_s: float
    left: NDArray[np.uint8] | None
    right: NDArray[np.uint8] | None
    frontend: FrontEndOutput | None = None
    read_ahead: Callable[[], None] = _no_read_ahead


def cache_file(cache: str | Path, index: int) -> Path:
    """The front-end cache file of frame ``index``."""
    return Path(cache) / f"{index:06d}.npz"


def read_cached(cache: str | Path, index: int) -> FrontEndOutput:
    """Frame ``index``'s front-end output from the cache."""
    return FrontEndOutput(*read_landmarks_npz(cache_file(cache, index)))


def write_cached(cache: str | Path, index: int, fe: FrontEndOutput) -> None:
    """Store frame ``index``'s front-end output in the cache."""
    write_landmarks_npz(cache_file(cache, index), *fe)


def cached_indices(seq: Sequence, start: int, total: int, cache: str | Path | None) -> set[int]:
    """The indices of the frames ``start``..``total - 1`` whose front-end output the cache holds."""
    if cache is None:
        return set()
    return {r.index for r in seq.frames[start:total] if cache_file(cache, r.index).is_file()}


def pairs_to_compute(seq: Sequence, start: int, total: int, cache: str | Path | None) -> int:
    """How many of the frames ``start``..``total - 1`` the front end computes (those the cache does not hold)."""
    return len(seq.frames[start:total]) - len(cached_indices(seq, start, total, cache))


def frames_to_process(
    seq: Sequence,
    start: int,
    total: int,
    cache: str | Path | None,
    need_images: bool,
    prefetch: Callable[[NDArray[np.uint8], NDArray[np.uint8]], object] | None = None,
) -> Generator[FrameInput, None, None]:
    """The frames to process: cached front-end results where they exist, images (read ahead) otherwise.

    ``prefetch`` is given each pair's images as soon as they have been read ahead (the front end's
    :meth:`~vision_submaps.frontend.stereo.StereoFrontend.prefetch`), unless that pair's front-end result is cached.
    Pairs read in the foreground (the first one) get none.
    """
    if cache is not None:
        Path(cache).mkdir(parents=True, exist_ok=True)
    refs = seq.frames[start:total]
    in_cache = cached_indices(seq, start, total, cache)
    if len(in_cache) == len(refs) and not need_images:
        for ref in refs:
            fe = read_cached(cache, ref.index)  # type: ignore[arg-type]
            yield FrameInput(ref.index, ref.timestamp_s, None, None, fe)
        return

    def then(frame: StereoFrame) -> None:
        if prefetch is not None and frame.index < total and frame.index not in in_cache:
            prefetch(frame.left, frame.right)

    # The next pair is read in the background once the current one has been through the front end (the runner
    # calls ``read_ahead``): the front end keeps both cores busy, the later stages only one. The pair then goes to
    # ``prefetch`` at once, so that its right image's detection runs on the core the later stages leave idle.
    with seq.reader(start) as reader:
        for frame in reader:
            if frame.index >= total:
                break
            item = FrameInput(
                frame.index,
                frame.timestamp_s,
                frame.left,
                frame.right,
                read_ahead=partial(reader.read_ahead, then),
            )
            if frame.index in in_cache:
                item.frontend = read_cached(cache, frame.index)  # type: ignore[arg-type]
                reader.read_ahead(then)
            yield item
