"""Ground truth for the evaluation: what a sequence, a recording or an annotation file says really happened.

:func:`read_truth` reads the true camera poses, area transitions, per-frame areas and true landmarks of a
sequence in the project's layout (its ``groundtruth/`` folder), of a recording another layout holds (its own
ground-truth poses plus an area annotation ``areas.csv``), or of an annotation CSV alone. The poses are those
of the rectified left camera, the camera of the run's ``trajectory.tum``, so both compare directly.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.opencv_yaml import read_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import InputError, SequenceError
from vision_submaps.core.formats import read_csv, read_tum
from vision_submaps.core.geometry import se3_inverse
from vision_submaps.datasets import nearest_index, open_sequence

from .trajectory import associate_poses

log = logging.getLogger(__name__)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Truth:
    """Ground truth of one sequence for evaluation.

    Attributes:
        timestamps_s: (F,) frame timestamps (seconds).
        positions_m: (F, 3) true camera centres in the truth's world frame, or None (annotation only).
        T_world_cam: (F, 4, 4) true poses of the rectified left camera (the camera of ``trajectory.tum``), or
            None.
        transitions: list of (frame, from_area, to_area).
        frame_areas: (F,) area name per frame, or None.
        landmark_positions_m: (L, 3) true landmark positions (world), or None.
        landmark_areas: (L,) area name per true landmark, or None.
        source: where the truth came from.
        pose_valid: (F,) True where the frame has a true pose (a recording's ground truth may start after the
            first images or stop before the last); ``positions_m`` and ``T_world_cam`` are NaN elsewhere.
            None: every frame has one (when there are poses).
    """

    timestamps_s: Array
    positions_m: Array | None
    T_world_cam: Array | None
    transitions: list[tuple[int, str, str]]
    frame_areas: NDArray[np.str_] | None = None
    landmark_positions_m: Array | None = None
    landmark_areas: NDArray[np.str_] | None = None
    source: Path = field(default_factory=Path)
    pose_valid: NDArray[np.bool_] | None = None

    @property
    def has_pose(self) -> NDArray[np.bool_]:
        """(F,) True where the frame has a true pose (all False without poses)."""
        if self.positions_m is None:
            return np.zeros(len(self.timestamps_s), dtype=bool)
        if self.pose_valid is None:
            return np.ones(len(self.positions_m), dtype=bool)
        return self.pose_valid

    @property
    def travelled_m(self) -> Array | None:
        """(F,) cumulative distance travelled along the true path, metres.

        Frames without a true pose hold NaN, and a step into or out of one counts as zero (see
        :func:`vision_submaps.evaluation.transitions.travel_along_truth` for the travel across such frames).
        """
        if self.positions_m is None:
            return None
        steps = np.linalg.norm(np.diff(self.positions_m, axis=0), axis=1)
        out = np.concatenate([[0.0], np.cumsum(np.nan_to_num(steps, nan=0.0))])
        out[~self.has_pose] = np.nan
        return out


def read_truth(path: str | Path) -> Truth:
    """Truth from a sequence folder or from an annotation file.

    * A sequence in the project's layout: everything in its ``groundtruth/`` folder.
    * A recording in another layout :func:`vision_submaps.datasets.sequence.open_sequence` reads (EuRoC/ASL, KITTI):
      the camera poses from its own ground truth (interpolated between the poses around each frame, each at
      most 50 ms away, or the nearest within 50 ms: see
      :func:`vision_submaps.evaluation.trajectory.associate_poses`; turned from the raw into the
      rectified left camera, whose poses ``trajectory.tum`` holds) and the areas
      from an annotation file ``areas.csv`` in the sequence folder: ``frame,area`` (as ``vision-submaps
      generate --layout euroc`` writes it; frames counted after pairing, with a warning when the pairing
      skipped some) or ``timestamp,area`` (EuRoC's ``#timestamp [ns]``, or seconds; each row goes to the
      nearest frame, :func:`_frames_of_timestamps`).
    * An annotation file: a CSV with a header ``frame,area`` (the area of each annotated frame; a transition
      is every frame whose area differs from the previous annotated frame's) or ``frame,from_area,to_area``
      (transitions listed directly).

    Frame indices are those of ``frames.csv`` of the results.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "truth not found (give a sequence folder or an annotation CSV)")
    if path.is_file():
        return _truth_from_annotation(path)
    gt_dir = path / "groundtruth"
    if not gt_dir.is_dir():
        return _truth_from_recording(path)
    times, poses = read_tum(gt_dir / "poses.tum")
    if (path / "rig.yaml").is_file():
        # The layout's poses are of the (raw) left camera; the run's trajectory is of the rectified one.
        poses = _rectified_left(poses, read_rig(path / "rig.yaml"))
    trans_rows = read_csv(gt_dir / "transitions.csv", required=("frame", "from_area", "to_area"))
    transitions = [(int(r["frame"]), r["from_area"], r["to_area"]) for r in trans_rows]
    frame_areas = None
    if (gt_dir / "areas.csv").is_file():
        frame_areas = _truth_from_annotation(gt_dir / "areas.csv", n_frames=len(times)).frame_areas
    lm_pos = lm_area = None
    if (gt_dir / "landmarks.csv").is_file():
        rows = read_csv(gt_dir / "landmarks.csv", required=("area", "x_m", "y_m", "z_m"))
        lm_pos = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows]).reshape(-1, 3)
        lm_area = np.array([r["area"] for r in rows])
    return Truth(times, poses[:, :3, 3].copy(), poses, transitions, frame_areas, lm_pos, lm_area, gt_dir)


#: Largest gap between a frame and the ground-truth pose taken for it, seconds.
MAX_POSE_GAP_S = 0.05


def _rectified_left(T_world_left: NDArray[np.float64], rig: StereoRig) -> NDArray[np.float64]:
    """Ground-truth poses of the raw left camera as poses of the rectified left camera (the camera of the run's
    ``trajectory.tum``), rotated by R1 from it: ``T_world_rectleft = T_world_left @ T_left_rectleft``."""
    return T_world_left @ se3_inverse(rig.T_rectleft_left)


def _truth_from_recording(path: Path) -> Truth:
    """Truth of a recording in a layout ``open_sequence`` reads: its poses plus ``areas.csv`` (see read_truth).

    The poses are those of the rectified left camera (the camera of the run's ``trajectory.tum``). Frames the
    ground truth does not cover (real recordings often start their ground truth after the first images) get
    no pose (``pose_valid``).

    Raises:
        InputError: not a readable recording, no ``areas.csv``, or no frame has a ground-truth pose.
    """
    try:
        seq = open_sequence(path)
    except SequenceError as exc:
        raise InputError(
            path,
            "no groundtruth/ folder and not a recording with ground truth "
            f"(expected a sequence in the project's layout, a EuRoC/KITTI recording or an annotation CSV): {exc}",
        ) from None
    ann = path / "areas.csv"
    if not ann.is_file():
        raise InputError(ann, "no area annotation (a CSV frame,area naming the area of the annotated frames)")
    times = np.array([f.timestamp_s for f in seq.frames], dtype=np.float64)
    areas = _truth_from_annotation(ann, n_frames=times.size, frame_times_s=times, skipped=seq.skipped)
    frame_areas = areas.frame_areas
    if seq.groundtruth is None:
        return Truth(times, None, None, areas.transitions, frame_areas, source=ann)
    gt = seq.groundtruth
    poses, valid = associate_poses(gt.timestamps_s, gt.T_world_cam, times, MAX_POSE_GAP_S)
    if not valid.any():
        raise InputError(
            gt.source,
            f"no ground-truth pose within {1e3 * MAX_POSE_GAP_S:.0f} ms of any frame (frames at "
            f"{times[0]:.3f}–{times[-1]:.3f} s, poses at {gt.timestamps_s[0]:.3f}–{gt.timestamps_s[-1]:.3f} s)",
        )
    poses[valid] = _rectified_left(poses[valid], seq.rig)
    return Truth(
        times, poses[:, :3, 3].copy(), poses, areas.transitions, frame_areas, source=ann, pose_valid=valid
    )


def _frames_of_timestamps(path: Path, column: str, values: list[str], frame_times_s: Array) -> list[int]:
    """The frame nearest each annotated time (a ``timestamp`` column, see :func:`_truth_from_annotation`).

    Raises:
        InputError: a value that is not a number, or a time more than half a frame period from every frame.
    """
    unit = column.lower().replace(" ", "")
    seconds = unit.endswith(("[s]", "_s")) or (
        not unit.endswith(("[ns]", "_ns")) and any("." in v for v in values)
    )
    try:
        stamps = np.array([float(v) for v in values]) * (1.0 if seconds else 1e-9)
    except ValueError:
        raise InputError(path, f"the {column!r} column must hold numbers") from None
    period = float(np.median(np.diff(frame_times_s))) if frame_times_s.size > 1 else math.inf
    k = nearest_index(frame_times_s, stamps)
    far = np.abs(frame_times_s[k] - stamps) > 0.5 * period
    if np.any(far):
        t = float(stamps[np.flatnonzero(far)[0]])
        raise InputError(
            path,
            f"{int(far.sum())} annotated time(s) match no frame (first {t:.3f} s; frames at "
            f"{frame_times_s[0]:.3f}–{frame_times_s[-1]:.3f} s)",
        )
    return [int(v) for v in k]


def _truth_from_annotation(
    path: Path,
    n_frames: int | None = None,
    frame_times_s: Array | None = None,
    skipped: Sequence[str] = (),
) -> Truth:
    """Transitions of an annotation file; with ``n_frames`` and a file annotated from its first frame, also
    the area of every frame (each row's area holds until the next row).

    Rows are keyed by ``frame`` or, for a recording (``frame_times_s`` given), by a first column
    ``timestamp`` (EuRoC's ``#timestamp [ns]``; nanoseconds, or seconds for ``timestamp_s``, ``timestamp [s]``
    or values with a decimal point): each row goes to the nearest frame. Frame numbers count the frames the
    pairing kept, so ``skipped`` (the pairing's notes) makes a frame-keyed annotation of a recording warn.
    Rows may come in any order (they are sorted by frame).

    Raises:
        InputError: no rows, unknown columns, a non-integer frame or time, a time far from every frame, or a
            frame listed twice.
    """
    rows = read_csv(path)
    if not rows:
        raise InputError(path, "annotation file has no rows")
    first = next(iter(rows[0]))
    times = frame_times_s if first.lower().startswith("timestamp") else None
    key = first if times is not None else "frame"
    if key not in rows[0]:
        raise InputError(path, f"missing column(s) frame (has {', '.join(rows[0])})")
    if "to_area" not in rows[0] and "area" not in rows[0]:
        raise InputError(path, f"expected columns {key},area or {key},from_area,to_area")
    if times is not None:
        frame_of = _frames_of_timestamps(path, first, [r[first] for r in rows], times)
    else:
        try:
            frame_of = [int(r["frame"]) for r in rows]
        except ValueError:
            raise InputError(path, "column 'frame' must hold integers") from None
        if skipped and frame_times_s is not None:
            log.warning(
                "%s: frames were skipped while pairing the recording (%s); the frame numbers of the annotation "
                "count the frames that were kept (annotate with a timestamp column to be independent of that)",
                path,
                skipped[0],
            )
    # Rows in frame order (a hand-written file may list them in any order); a frame listed twice is ambiguous.
    order = sorted(range(len(rows)), key=frame_of.__getitem__)
    rows = [rows[k] for k in order]
    frames = [frame_of[k] for k in order]
    twice = sorted({a for a, b in zip(frames, frames[1:], strict=False) if a == b})
    if twice:
        raise InputError(
            path, f"frame {twice[0]} is annotated twice ({len(twice)} frame(s) listed more than once)"
        )
    if "to_area" in rows[0]:
        transitions = [(f, r.get("from_area", ""), r["to_area"]) for f, r in zip(frames, rows, strict=True)]
        return Truth(np.zeros(0), None, None, transitions, source=path)
    areas = [r["area"] for r in rows]
    transitions = [
        (frames[k], areas[k - 1], areas[k]) for k in range(1, len(rows)) if areas[k] != areas[k - 1]
    ]
    frame_areas = None
    if n_frames is not None and frames[0] == 0:
        starts = np.asarray(frames)
        frame_areas = np.asarray(areas)[np.searchsorted(starts, np.arange(n_frames), side="right") - 1]
    return Truth(np.zeros(0), None, None, transitions, frame_areas, source=path)
