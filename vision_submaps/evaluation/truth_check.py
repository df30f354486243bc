"""Checks that a truth is of the run's sequence, and clips it to the frames the run processed.

Scores against the truth of another sequence would be numbers without meaning, so a mismatch of frame counts
or timestamps is an error; a run that stopped early is scored on its processed frames, with a warning.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import InputError, SequenceError
from vision_submaps.datasets import open_sequence

from .results import read_run_json
from .truth import Truth

Array = NDArray[np.float64]

#: Largest difference between a frame's timestamp in the results and in the truth, seconds.
MAX_TIME_MISMATCH_S = 1e-3

#: States of ``run.json`` of a run that did not process its sequence to the end.
STOPPED_STATES = ("running", "failed", "interrupted")


def match_run_and_truth(
    results: Path, res: dict[str, Any], truth: Truth, truth_path: Path
) -> tuple[Truth, list[str]]:
    """Check that the truth is of the run's sequence and clip it to the frames the run processed.

    The truth must have the frames of the run's sequence: as many frames as the sequence the run read
    (``input`` of ``run.json``, when it is still readable), with the same timestamps (within
    :data:`MAX_TIME_MISMATCH_S`) where both have them, and the processed frames at the same times. A run that
    stopped early (``--max-frames``: fewer frames than its sequence; or state running, failed or interrupted
    in ``run.json``) is scored on its processed frames: the truth is clipped to them and the transitions after
    its last frame are not counted. A run that did not stop early must cover the whole truth.

    Args:
        results: the results folder (for ``run.json`` and messages).
        res: what :func:`vision_submaps.evaluation.results.read_results` returned for it.
        truth: the truth.
        truth_path: where the truth was read from (``--truth``).

    Returns:
        The truth clipped to the processed frames, and the warnings (one line each) for the report.

    Raises:
        InputError: the truth is of another sequence (frame counts or timestamps differ), or a transition of a
            frame-only annotation lies after the last frame of a run that processed its whole sequence.
    """
    frames = res["frames"]
    last = int(frames.max())
    run = read_run_json(results)
    src = _sequence_times(run, truth_path)
    n_true = len(truth.timestamps_s)
    if src is not None and n_true:
        _check_truth_of_sequence(truth, *src)
    n_seq = len(src[1]) if src is not None else (n_true if n_true else None)
    stopped_why = _why_stopped_early(run, frames, n_seq, src is not None, truth_path)
    warnings: list[str] = []
    if n_true:
        _check_truth_of_results(truth, res, stopped_why)
    else:
        _check_annotation_within_run(truth, last, stopped_why)
    if stopped_why is not None:
        n_after = sum(t[0] > last for t in truth.transitions)
        total = f" of {n_seq}" if n_seq is not None else ""
        warnings.append(
            f"the run stopped early ({stopped_why}): scored on frames 0–{last}{total}; "
            f"{n_after} true transition(s) after frame {last} not counted"
        )
        truth = _clip_truth(truth, last + 1)
    return truth, warnings


def _check_truth_of_sequence(truth: Truth, path: Path, times: Array) -> None:
    """Refuse a truth whose frames differ from those of the run's sequence ``path`` (count or timestamps)."""
    n_true = len(truth.timestamps_s)
    if len(times) != n_true:
        raise InputError(
            truth.source,
            f"truth has {n_true} frames but the run's sequence {path} has {len(times)}: "
            "give the truth of the sequence the run processed",
        )
    k = _first_time_mismatch(times, truth.timestamps_s)
    if k is not None:
        raise InputError(
            truth.source,
            f"timestamps do not match the run's sequence {path}: frame {k} is at {times[k]:.6f} s there "
            f"and at {truth.timestamps_s[k]:.6f} s in the truth",
        )


def _why_stopped_early(
    run: dict[str, Any], frames: NDArray[np.int64], n_seq: int | None, has_sequence: bool, truth_path: Path
) -> str | None:
    """Why the run did not process its whole sequence (for the warning), or None when it did.

    Args:
        run: its ``run.json``.
        frames: the processed frames.
        n_seq: the number of frames of its sequence, or None when unknown.
        has_sequence: whether the run's sequence itself was read (``n_seq`` is then its frame count).
        truth_path: where the truth was read from.
    """
    state = run.get("state")
    last = int(frames.max())
    if state in STOPPED_STATES:
        return f"state {state} in run.json"
    if n_seq is not None and last + 1 < n_seq and (has_sequence or _same_path(run, truth_path)):
        return f"{len(frames)} of its sequence's {n_seq} frames processed"
    return None


def _check_truth_of_results(truth: Truth, res: dict[str, Any], stopped_why: str | None) -> None:
    """Refuse a truth with timestamps whose frames or times differ from the results', or that goes on past the
    last processed frame of a run that did not stop early."""
    frames = res["frames"]
    last = int(frames.max())
    n_true = len(truth.timestamps_s)
    if last >= n_true:
        raise InputError(
            truth.source,
            f"truth has {n_true} frames but the results have {len(frames)} (up to frame {last})",
        )
    k = _first_time_mismatch(truth.timestamps_s[frames], res["timestamps_s"])
    if k is not None:
        raise InputError(
            truth.source,
            f"timestamps do not match the results: frame {int(frames[k])} is at {res['timestamps_s'][k]:.6f} s "
            f"in the results and {truth.timestamps_s[frames[k]]:.6f} s in the truth",
        )
    if last + 1 < n_true and stopped_why is None:
        raise InputError(
            truth.source,
            f"truth has {n_true} frames but the run processed {len(frames)} (frames {frame_range(frames)}) "
            "and did not stop early: give the truth of the sequence the run processed",
        )


def _check_annotation_within_run(truth: Truth, last: int, stopped_why: str | None) -> None:
    """Refuse a frame-only annotation with a transition after the last frame of a run that did not stop early."""
    beyond = [t[0] for t in truth.transitions if t[0] > last]
    if beyond and stopped_why is None:
        raise InputError(
            truth.source,
            f"transition at frame {beyond[0]} but the run's last frame is {last} and it did not stop "
            "early: give the annotation of the sequence the run processed",
        )


def _same_path(run: dict[str, Any], truth_path: Path) -> bool:
    """Whether ``run.json`` names the truth's own folder as the run's input."""
    src = run.get("input")
    return isinstance(src, str) and bool(src) and Path(src).resolve() == truth_path.resolve()


def _sequence_times(run: dict[str, Any], truth_path: Path) -> tuple[Path, Array] | None:
    """Timestamps of the sequence a run processed (``input`` of ``run.json``), when it is still readable and
    is not the truth's own sequence; None otherwise."""
    if not run.get("input"):
        return None
    src = Path(run["input"])
    if not src.is_dir() or src.resolve() == truth_path.resolve():
        return None
    seq_log = logging.getLogger("vision_submaps.datasets")
    level = seq_log.level
    seq_log.setLevel(logging.ERROR)  # its pairing notes were shown by the run
    try:
        seq = open_sequence(src)
    except SequenceError:
        return None
    finally:
        seq_log.setLevel(level)
    return src, np.array([f.timestamp_s for f in seq.frames], dtype=np.float64)


def frame_range(frames: NDArray[np.int64]) -> str:
    """``first–last`` of the frames, or ``none``."""
    return f"{int(frames[0])}–{int(frames[-1])}" if len(frames) else "none"


def _clip_truth(truth: Truth, n_frames: int) -> Truth:
    """The truth of the first ``n_frames`` frames: transitions after them are dropped."""

    def cut(a: Any) -> Any:
        return None if a is None else a[:n_frames]

    return replace(
        truth,
        timestamps_s=truth.timestamps_s[:n_frames],
        positions_m=cut(truth.positions_m),
        T_world_cam=cut(truth.T_world_cam),
        pose_valid=cut(truth.pose_valid),
        frame_areas=cut(truth.frame_areas),
        transitions=[t for t in truth.transitions if t[0] < n_frames],
    )


def _first_time_mismatch(a: NDArray[np.float64], b: NDArray[np.float64]) -> int | None:
    """Index of the first pair of timestamps more than :data:`MAX_TIME_MISMATCH_S` apart, or None."""
    off = np.flatnonzero(np.abs(a - b) > MAX_TIME_MISMATCH_S)
    return int(off[0]) if off.size else None
