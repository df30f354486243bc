"""Run the pipeline over a whole sequence and write the results folder (see :mod:`vision_submaps.run.results`).

Results are written as the run goes (``frames.csv`` and ``trajectory.tum`` row by row); the landmark map,
the local maps and ``run.json`` are refreshed at every checkpoint and at the end, also when the run is
interrupted. ``resume=True`` continues from the last checkpoint: the pipeline state is restored from
``checkpoint.pkl``, the streams are cut back to it and the remaining frames are processed, giving the same
output as an uninterrupted run. The pipeline never reads ground truth.

The loop is here; the frames it is fed come from :mod:`~vision_submaps.run.frames`, what it records goes
through :mod:`~vision_submaps.run.recorder` and its checkpoints through :mod:`~vision_submaps.run.checkpoint`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vision_submaps.core.errors import InputError, SequenceError
from vision_submaps.datasets import Sequence, open_sequence
from vision_submaps.frontend.rectification import check_rectified

from .checkpoint import Checkpoints
from .frames import FrameInput, frames_to_process, pairs_to_compute, write_cached
from .pipeline import FrameRecord, FrontEndOutput, Pipeline, PipelineConfig
from .recorder import ResultsRecorder, RunSeries, is_recognition
from .results import ResultsWriter

if TYPE_CHECKING:
    from .viewer import RerunRecorder

log = logging.getLogger(__name__)

ProgressFn = Callable[[int, int, float], None]  # (frames done, total, frames per second)


@dataclass(frozen=True)
class RunSummary:
    """Totals of a run (also in ``run.json``; area changes do not count recognitions)."""

    out_dir: Path
    n_frames: int
    n_local_maps: int
    n_area_changes: int
    fps: float
    state: str


def run_sequence(
    sequence: str | Path | Sequence,
    out_dir: str | Path,
    cfg: PipelineConfig | None = None,
    overwrite: bool = False,
    resume: bool = False,
    max_frames: int | None = None,
    progress: ProgressFn | None = None,
    plots: bool | None = None,
    rerun_path: str | Path | None = None,
    skip_unreadable: bool = False,
    frontend_cache: str | Path | None = None,
) -> RunSummary:
    """Process a sequence and write the results folder.

    Args:
        sequence: a sequence folder (any supported layout) or an opened :class:`Sequence`.
        out_dir: the results folder.
        cfg: the configuration (defaults when None; on resume the checkpoint's configuration is used).
        overwrite: replace an existing results folder.
        resume: continue an interrupted run from its last checkpoint.
        max_frames: process at most this many frames.
        progress: called after every frame with (done, total, frames per second).
        plots: write the plots at the end; None follows the configuration's ``run.plots``, True or False
            overrides it.
        frontend_cache: a folder of per-frame front-end results (``NNNNNN.npz``) to reuse and extend; only
            valid for one sequence and one ``stereo`` configuration (used by ``compare``, which runs several
            methods on the same frames).
        skip_unreadable: skip unreadable images with a warning instead of failing (when ``sequence`` is a path).
        rerun_path: also record the run for the Rerun viewer into this ``.rrd`` file (needs the ``viewer`` extra).

    Raises:
        OutputError: the folder exists (without overwrite/resume), there is nothing to resume, or the checkpoint
            belongs to another sequence or configuration.
        SequenceError: nothing to process (``max_frames`` < 1, or every pair unreadable), or the pairs are
            clearly not rectified.
    """
    seq = (
        sequence
        if isinstance(sequence, Sequence)
        else open_sequence(sequence, skip_unreadable=skip_unreadable)
    )
    out = Path(out_dir)
    if max_frames is not None and max_frames < 1:
        raise SequenceError(seq.path, f"nothing to process: max_frames is {max_frames} (give at least 1)")
    total = len(seq) if max_frames is None else min(len(seq), max_frames)
    checkpoints = Checkpoints(out, seq)
    if resume:
        recorder = _resume(seq, out, cfg, checkpoints, total)
    else:
        recorder = _start(seq, out, cfg or PipelineConfig(), overwrite, total)
    pipe = recorder.pipe
    viewer = _open_viewer(rerun_path)
    recorder.write_started()
    clock = _Clock(total, progress)
    state = "running"
    try:
        _process_frames(seq, pipe, recorder, checkpoints, viewer, clock, frontend_cache)
        if not recorder.series.frames:
            raise SequenceError(
                seq.path, f"no readable stereo pair among the {total} frames: nothing was processed"
            )
        state = "finished"
    except KeyboardInterrupt:
        state = "interrupted"
        raise
    finally:
        summary = _finish(
            recorder, checkpoints, viewer, clock, state, pipe.cfg.run.plots if plots is None else plots
        )
    return summary


def _start(seq: Sequence, out: Path, cfg: PipelineConfig, overwrite: bool, total: int) -> ResultsRecorder:
    """A new run: the sequence checked, the results folder created, a new pipeline."""
    if overwrite or not out.exists():  # an existing folder is refused just below, without the check
        check_sequence_rectified(seq, cfg, total)
    writer = ResultsWriter(out, overwrite=overwrite)
    pipe = Pipeline(seq.rectified_rig, cfg, rate_hz=seq.rate_hz)
    return ResultsRecorder(out, seq, pipe, RunSeries(), writer, total)


def _resume(
    seq: Sequence, out: Path, cfg: PipelineConfig | None, checkpoints: Checkpoints, total: int
) -> ResultsRecorder:
    """A resumed run: the checkpoint's pipeline and series, the streams cut back to its frames."""
    pipe, series = checkpoints.load(cfg)
    writer = ResultsWriter(out, resume_from=len(series.frames))
    log.info("resuming %s at frame %d", out, pipe.frames_done)
    return ResultsRecorder(out, seq, pipe, series, writer, total)


def _open_viewer(rerun_path: str | Path | None) -> RerunRecorder | None:
    """The Rerun recording of the run, when one is asked for."""
    if rerun_path is None:
        return None
    from .viewer import RerunRecorder

    return RerunRecorder(rerun_path)


@dataclass
class _Clock:
    """Frames processed by this call (not those before a resume) and their rate, for ``progress`` and
    ``run.json``."""

    total: int
    progress: ProgressFn | None
    t_start: float = field(default_factory=time.perf_counter)
    n_done: int = 0

    def tick(self, frame_index: int) -> None:
        """Frame ``frame_index`` is done."""
        self.n_done += 1
        elapsed = time.perf_counter() - self.t_start
        if self.progress is not None:
            self.progress(frame_index + 1, self.total, self.n_done / elapsed if elapsed > 0 else 0.0)

    def rate(self) -> tuple[float, float]:
        """(seconds since the start, frames per second)."""
        elapsed = time.perf_counter() - self.t_start
        return elapsed, self.n_done / elapsed if elapsed > 0 else 0.0


def _process_frames(
    seq: Sequence,
    pipe: Pipeline,
    recorder: ResultsRecorder,
    checkpoints: Checkpoints,
    viewer: RerunRecorder | None,
    clock: _Clock,
    frontend_cache: str | Path | None,
) -> None:
    """The loop: every frame from the pipeline's next one (0, or the checkpoint's on resume) through the
    pipeline, recorded, shown, checkpointed."""
    cfg = pipe.cfg
    K_rect = seq.rectified_rig.K_rect
    pipe.expect_pairs(pairs_to_compute(seq, pipe.frames_done, clock.total, frontend_cache))
    # Closing the frames first stops the reader's thread, and with it any right image it is still handing
    # to the front end, before the front end is closed.
    frames = frames_to_process(
        seq,
        pipe.frames_done,
        clock.total,
        frontend_cache,
        need_images=viewer is not None,
        prefetch=pipe.prefetch if cfg.run.prefetch_right else None,
    )
    # The front end runs its own two threads (left and right image); nested thread pools inside OpenCV and
    # the OpenMP and BLAS runtimes would oversubscribe the cores.
    with single_threaded_libraries(), closing(frames):
        for frame in frames:
            rec = pipe.process_landmarks(
                frame.index, frame.timestamp_s, *_front_end(pipe, frame, frontend_cache)
            )
            recorder.add(rec)
            if viewer is not None and frame.left is not None:
                _show(viewer, pipe, frame.left, rec, K_rect)
            clock.tick(frame.index)
            if Checkpoints.due(cfg, frame.index, clock.total):
                recorder.write_maps()
                checkpoints.save(pipe, recorder.series)


def _front_end(pipe: Pipeline, frame: FrameInput, frontend_cache: str | Path | None) -> FrontEndOutput:
    """The frame's front-end output: from the cache, or computed (then the next pair is read ahead and the
    output is added to the cache)."""
    if frame.frontend is None:
        assert frame.left is not None and frame.right is not None
        frame.frontend = pipe.front_end(frame.left, frame.right, frame.index)
        frame.read_ahead()
        if frontend_cache is not None:
            write_cached(frontend_cache, frame.index, frame.frontend)
    else:
        pipe.follow_cached(frame.frontend)
    return frame.frontend


def _show(
    viewer: RerunRecorder, pipe: Pipeline, left: np.ndarray, rec: FrameRecord, K_rect: np.ndarray
) -> None:
    """Log a frame to the Rerun recording; the landmarks too at an area change and every 20th frame."""
    lm = rec.landmarks
    viewer.log_frame(
        rec.frame,
        rec.timestamp_s,
        left,
        (lm.center_px, lm.major_px, lm.minor_px, lm.angle_deg),
        rec.matched_mask,
        rec.T_world_cam,
        int(rec.row["local_map"]),
        float(rec.row["ncut"]),
        float(rec.row["lambda2"]),
        bool(rec.row["new_area"]) and not is_recognition(rec.row),
        K_rect,
    )
    if rec.row["new_area"] or (rec.frame + 1) % 20 == 0:
        pts, ids, maps = pipe.landmarks_world()
        viewer.log_landmarks(rec.frame, pts, maps, ids)


def _finish(
    recorder: ResultsRecorder,
    checkpoints: Checkpoints,
    viewer: RerunRecorder | None,
    clock: _Clock,
    state: str,
    plots: bool,
) -> RunSummary:
    """End a run however it ended: the streams closed, the maps, plots and ``run.json`` written, the
    checkpoint removed when it finished (``state`` "running": it failed)."""
    pipe, series = recorder.pipe, recorder.series
    recorder.close()
    elapsed, fps = clock.rate()
    recorder.write_maps()
    if state == "finished":
        if plots and series.frames:
            recorder.write_plots()
        checkpoints.remove()
    elif state == "running":
        state = "failed"
    recorder.write_ended(state, fps, elapsed)
    pipe.close()
    if viewer is not None:
        pts, ids, maps = pipe.landmarks_world()
        viewer.log_landmarks(pipe.frames_done, pts, maps, ids)
        viewer.close()
    return RunSummary(recorder.out, len(series.frames), len(set(series.maps)), len(series.events), fps, state)


def check_sequence_rectified(
    seq: Sequence, cfg: PipelineConfig, total: int, n_pairs: int = 3, min_matches: int = 15
) -> None:
    """Refuse a sequence whose (rectified) pairs are clearly not rectified, before anything is written.

    Region descriptors are matched without the row constraint on ``n_pairs`` pairs spread over the first
    ``total`` frames (:func:`vision_submaps.frontend.rectification.check_rectified`). Raw images declared
    rectified, or a wrong rig, put the matches far off their rows in every pair; the sequence is refused only
    when every conclusive pair (at least ``min_matches`` matches) says so, so that one pair of repetitive
    texture, whose matches without the row constraint can pair look-alike regions of other rows, cannot stop
    a good sequence.

    Raises:
        SequenceError: the matches of every conclusive pair are clearly off their rows.
    """
    n = min(total, len(seq))
    bad: list[tuple[int, Path, str]] = []
    for i in sorted({int(k) for k in np.linspace(0, max(n - 1, 0), num=min(n_pairs, n))}):
        try:
            frame = seq.load(seq.frames[i])
        except (InputError, SequenceError):
            if seq.skip_unreadable:
                continue
            raise
        verdict = check_rectified(frame.left, frame.right, cfg.frontend, min_matches=min_matches, warn=False)
        if verdict.n_matches < min_matches:
            continue  # inconclusive
        if verdict.rectified:
            return
        bad.append((i, frame.left_path, verdict.message))
    if bad:
        i, path, message = bad[0]
        raise SequenceError(
            path,
            f"frame {i} after rectification: {message} (so are all {len(bad)} pairs checked). "
            "Give the raw calibration (a rig with rectified: false, or the recording's own sensor files) so "
            "that the pipeline rectifies the images, or check the rig",
        )


@contextmanager
def single_threaded_libraries() -> Iterator[None]:
    """Limit the internal thread pools of OpenCV, OpenMP and BLAS to one thread inside the block.

    The previous limits are restored on leaving the block, also when it raises.

    Example:
        >>> with single_threaded_libraries():  # doctest: +SKIP
        ...     frontend.process(left, right)
    """
    import cv2
    from threadpoolctl import threadpool_limits

    cv2_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    limits = threadpool_limits(limits=1)
    try:
        yield
    finally:
        cv2.setNumThreads(cv2_threads)
        limits.restore_original_limits()
