"""Run the pipeline over a whole sequence and write the results folder (see :mod:`vision_submaps.run.results`).

Results are written as the run goes (``frames.csv`` and ``trajectory.tum`` row by row); the landmark map,
the local maps and ``run.json`` are refreshed at every checkpoint and at the end, also when the run is
interrupted. ``resume=True`` continues from the last checkpoint: the pipeline state is restored from
``checkpoint.pkl``, the streams are cut back to it and the remaining frames are processed, giving the same
output as an uninterrupted run. The pipeline never reads ground truth.
"""

from __future__ import annotations

import logging
import math
import pickle
import platform
import time
from collections.abc import Callable, Generator, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps import __version__
from vision_submaps.areas.detector import AreaConfig
from vision_submaps.areas.topology import RECOGNISED_EVENT
from vision_submaps.core.config import to_dict
from vision_submaps.core.errors import InputError, OutputError, SequenceError
from vision_submaps.core.formats import (
    format_tum_line,
    read_json,
    read_landmarks_npz,
    write_json,
    write_landmarks_npz,
    write_ply,
)
from vision_submaps.core.types import StereoLandmarks
from vision_submaps.datasets.sequence import Sequence, StereoFrame, open_sequence
from vision_submaps.frontend.stereo import check_rectified

from .pipeline import FrameRecord, Pipeline, PipelineConfig
from .plots import plot_cut_series, plot_similarity, plot_topdown
from .results import ResultsWriter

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


class _Series:
    """The per-frame values the plots need, kept small (a few floats per frame)."""

    def __init__(self) -> None:
        self.frames: list[int] = []
        self.ncut: list[float] = []
        self.lambda2: list[float] = []
        self.positions: list[np.ndarray] = []
        self.maps: list[int] = []
        self.events: list[int] = []  # area changes: a split or the re-entry of a closed map
        self.recognitions: list[
            int
        ] = []  # a young map recognised as a closed one: the map changes, not the area

    def add(self, rec: FrameRecord) -> None:
        self.frames.append(rec.frame)
        self.ncut.append(float(rec.row["ncut"]))
        self.lambda2.append(float(rec.row["lambda2"]))
        self.positions.append(rec.T_world_cam[:3, 3].copy())
        self.maps.append(int(rec.row["local_map"]))
        if rec.row["new_area"]:
            (self.recognitions if _is_recognition(rec.row) else self.events).append(rec.frame)


def _is_recognition(row: dict[str, Any]) -> bool:
    """True for a ``frames.csv`` row where a young map was recognised as a closed one (not an area change)."""
    return bool(row["new_area"]) and row.get("event") == RECOGNISED_EVENT


def _write_maps(pipe: Pipeline, out: Path) -> None:
    pts, ids, maps = pipe.landmarks_world()
    write_ply(out / "landmarks.ply", pts, scalars={"landmark_id": ids, "local_map": maps})
    write_json(out / "local_maps.json", pipe.local_maps_json())


def _plot_cuts(
    out: Path,
    frames: NDArray[np.int64],
    ncut: NDArray[np.float64],
    lambda2: NDArray[np.float64],
    areas: AreaConfig,
    events: NDArray[np.int64],
    recognitions: NDArray[np.int64],
    entries: NDArray[np.int64],
    true_transitions: NDArray[np.int64] | None = None,
) -> Path:
    """``plots/ncut_lambda2.png`` (paper Fig. 4) with the thresholds of ``areas``."""
    return plot_cut_series(
        out / "plots" / "ncut_lambda2.png",
        frames,
        ncut,
        lambda2,
        areas.ncut_max,
        areas.lambda2_max,
        events,
        true_transitions,
        entries=entries,
        recognitions=recognitions,
    )


def _write_plots(pipe: Pipeline, series: _Series, out: Path, cfg: PipelineConfig) -> list[Path]:
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    written = []
    frames = np.array(series.frames, dtype=np.int64)
    written.append(
        _plot_cuts(
            out,
            frames,
            np.array(series.ncut),
            np.array(series.lambda2),
            cfg.areas,
            np.array(series.events, dtype=np.int64),
            np.array(series.recognitions, dtype=np.int64),
            np.array(
                [e.entered_frame for e in pipe.topology.edges if e.kind != RECOGNISED_EVENT], dtype=np.int64
            ),
        )
    )
    pts, _, maps = pipe.landmarks_world()
    traj = np.array(series.positions).reshape(-1, 3)
    ev_idx = np.searchsorted(frames, np.array(series.events, dtype=np.int64))
    written.append(
        plot_topdown(
            plots / "map_topdown.png", pts, maps, traj, np.array(series.maps, dtype=np.int64), ev_idx
        )
    )
    sim = pipe.detector.graph.similarity()
    if len(sim.ids) and sim.W.nnz:
        # Rows in landmark-id order, i.e. order of creation: the matrix is then band diagonal as in Fig. 2,
        # and each cluster of the spectral bisection of the final graph is shown as a block.
        from vision_submaps.areas.spectral import bisect

        # Landmarks without any covisibility edge (e.g. those of a re-entered map not seen since) are left out:
        # their rows are empty.
        order = np.argsort(sim.ids)
        W = sim.W.toarray()[np.ix_(order, order)]
        linked = np.flatnonzero(W.sum(axis=1) > 0)
        W = W[np.ix_(linked, linked)]
        bis = bisect(W, replace(cfg.areas.spectral, min_cluster_size=cfg.areas.min_cluster_size))
        labels = np.asarray(bis.labels, dtype=np.int64) if bis.split else None
        left_out = (
            f"; {len(order) - len(linked)} without covisibility left out" if len(linked) < len(order) else ""
        )
        title = f"similarity matrix of local map {pipe.mapper.map_id} ({len(linked)} landmarks{left_out})"
        if bis.split:
            sides = np.bincount(bis.labels[bis.labels >= 0], minlength=2)
            title += f"\nbisection into {sides[0]} + {sides[1]}: Ncut {bis.ncut:.3f}, λ2 {bis.lambda2:.3f}"
        written.append(plot_similarity(plots / "similarity.png", W, labels, title))
    return written


def plot_with_truth(results: str | Path, res: dict[str, Any], report: dict[str, Any]) -> Path | None:
    """Redraw ``plots/ncut_lambda2.png`` with the true transitions (dotted) once the truth is known.

    Args:
        results: the results folder.
        res: what :func:`vision_submaps.evaluation.metrics.read_results` returned for it.
        report: what :func:`vision_submaps.evaluation.metrics.evaluate_results` returned for it.

    Returns:
        The plot, or None when the run wrote no plots (``run_sequence(..., plots=False)``: no
        ``plots/ncut_lambda2.png``) or ``frames.csv`` has no ``ncut`` column.
    """
    out = Path(results)
    rows = res["rows"]
    if not (out / "plots" / "ncut_lambda2.png").is_file() or not rows or "ncut" not in rows[0]:
        return None
    areas = AreaConfig()
    if (out / "run.json").is_file():
        used = read_run(out).get("config", {}).get("areas", {})
        areas = replace(
            areas,
            ncut_max=float(used.get("ncut_max", areas.ncut_max)),
            lambda2_max=float(used.get("lambda2_max", areas.lambda2_max)),
        )
    return _plot_cuts(
        out,
        res["frames"],
        np.array([float(r["ncut"]) for r in rows]),
        np.array([float(r["lambda2"]) for r in rows]),
        areas,
        np.array([d["decided_frame"] for d in report["decisions"]], dtype=np.int64),
        np.array(report["recognitions"], dtype=np.int64),
        np.array([d["entered_frame"] for d in report["decisions"]], dtype=np.int64),
        np.array([e["true_frame"] for e in report["transitions"]["per_transition"]], dtype=np.int64),
    )


def _run_json(out: Path, seq: Sequence, pipe: Pipeline, extra: dict[str, Any]) -> None:
    cfg = pipe.cfg
    data = {
        "package": "vision_submaps",
        "version": __version__,
        "python": platform.python_version(),
        "input": str(seq.path.resolve()),
        "layout": seq.layout,
        # The rectified rig the pipeline ran with; ``rectified_input`` says whether the recording was already
        # rectified (False: the pipeline rectified it with the rig's calibration).
        "rig": {**seq.rectified_rig.summary(), "rectified_input": seq.rig.is_rectified},
        "config": to_dict(cfg),
        # The frame rate, and the persistence the area detector runs with at that rate (AreaConfig.at_rate).
        "rate_hz": seq.rate_hz if math.isfinite(seq.rate_hz) else None,
        "persist_runs_at_rate": pipe.detector.config.persist_runs,
    }
    data.update(extra)
    write_json(out / "run.json", data)


def run_sequence(
    sequence: str | Path | Sequence,
    out_dir: str | Path,
    cfg: PipelineConfig | None = None,
    overwrite: bool = False,
    resume: bool = False,
    max_frames: int | None = None,
    progress: ProgressFn | None = None,
    plots: bool = True,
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
        plots: write the plots at the end.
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
    ckpt = out / "checkpoint.pkl"
    identity = _sequence_identity(seq)
    if resume:
        if not ckpt.is_file():
            raise OutputError(out, "nothing to resume: no checkpoint.pkl (run without --resume)")
        with ckpt.open("rb") as f:
            saved = pickle.load(f)
        pipe: Pipeline = saved["pipeline"]
        series: _Series = saved["series"]
        _check_resume(out, saved.get("sequence"), identity, cfg, pipe.cfg)
        cfg = pipe.cfg
        start = pipe.frames_done
        writer = ResultsWriter(out, resume_from=len(series.frames))
        log.info("resuming %s at frame %d", out, start)
    else:
        cfg = cfg or PipelineConfig()
        if overwrite or not out.exists():  # an existing folder is refused just below, without the check
            check_sequence_rectified(seq, cfg, total)
        writer = ResultsWriter(out, overwrite=overwrite)
        pipe = Pipeline(seq.rectified_rig, cfg, rate_hz=seq.rate_hz)
        series = _Series()
        start = 0
    recorder = None
    if rerun_path is not None:
        from .viewer import RerunRecorder

        recorder = RerunRecorder(rerun_path)
    K_rect = seq.rectified_rig.K_rect
    state = "running"
    _run_json(out, seq, pipe, {"state": state, "frames_total": total})
    t_start = time.perf_counter()
    n_done_here = 0
    # The front end runs its own two threads (left and right image); nested thread pools inside OpenCV and
    # the OpenMP and BLAS runtimes would oversubscribe the cores.
    try:
        # Closing the frames first stops the reader's thread, and with it any right image it is still handing
        # to the front end, before the front end is closed.
        frames = _frames(
            seq,
            start,
            total,
            frontend_cache,
            need_images=recorder is not None,
            prefetch=pipe.prefetch if cfg.prefetch_right else None,
        )
        with single_threaded_libraries(), closing(frames):
            for frame in frames:
                if frame.landmarks is None:
                    assert frame.left is not None and frame.right is not None
                    frame.landmarks, frame.n_regions, frame.t_frontend_ms, frame.scan = pipe.front_end(
                        frame.left, frame.right, frame.index
                    )
                    frame.read_ahead()
                    if frontend_cache is not None:
                        write_landmarks_npz(
                            Path(frontend_cache) / f"{frame.index:06d}.npz",
                            frame.landmarks,
                            frame.n_regions,
                            frame.t_frontend_ms,
                            frame.scan,
                        )
                rec = pipe.process_landmarks(
                    frame.index,
                    frame.timestamp_s,
                    frame.landmarks,
                    frame.n_regions,
                    frame.t_frontend_ms,
                    frame.scan,
                )
                writer.add_frame(rec.row, format_tum_line(frame.timestamp_s, rec.T_world_cam))
                series.add(rec)
                if recorder is not None and frame.left is not None:
                    lm = rec.landmarks
                    recorder.log_frame(
                        frame.index,
                        frame.timestamp_s,
                        frame.left,
                        (lm.center_px, lm.major_px, lm.minor_px, lm.angle_deg),
                        rec.matched_mask,
                        rec.T_world_cam,
                        int(rec.row["local_map"]),
                        float(rec.row["ncut"]),
                        float(rec.row["lambda2"]),
                        bool(rec.row["new_area"]) and not _is_recognition(rec.row),
                        K_rect,
                    )
                    if rec.row["new_area"] or (frame.index + 1) % 20 == 0:
                        pts, ids, maps = pipe.landmarks_world()
                        recorder.log_landmarks(frame.index, pts, maps, ids)
                n_done_here += 1
                elapsed = time.perf_counter() - t_start
                if progress is not None:
                    progress(frame.index + 1, total, n_done_here / elapsed if elapsed > 0 else 0.0)
                if (
                    cfg.checkpoint_every
                    and (frame.index + 1) % cfg.checkpoint_every == 0
                    and frame.index + 1 < total
                ):
                    _write_maps(pipe, out)
                    tmp = ckpt.with_suffix(".tmp")
                    with tmp.open("wb") as f:
                        pickle.dump(
                            {"pipeline": pipe, "series": series, "sequence": identity},
                            f,
                            protocol=pickle.HIGHEST_PROTOCOL,
                        )
                    tmp.replace(ckpt)
        if not series.frames:
            raise SequenceError(
                seq.path, f"no readable stereo pair among the {total} frames: nothing was processed"
            )
        state = "finished"
    except KeyboardInterrupt:
        state = "interrupted"
        raise
    finally:
        writer.close()
        elapsed = time.perf_counter() - t_start
        fps = n_done_here / elapsed if elapsed > 0 else 0.0
        _write_maps(pipe, out)
        if state == "finished":
            if plots and series.frames:
                _write_plots(pipe, series, out, cfg)
            if ckpt.is_file():
                ckpt.unlink()
        elif state == "running":
            state = "failed"
        n_maps = len(set(series.maps))
        _run_json(
            out,
            seq,
            pipe,
            {
                "state": state,
                "frames_total": total,
                "frames_done": len(series.frames),
                "local_maps": n_maps,
                "area_changes": len(series.events),
                "area_change_frames": series.events,
                "recognition_frames": series.recognitions,
                "fps": fps,
                "wall_time_s": elapsed,
            },
        )
        pipe.close()
        if recorder is not None:
            pts, ids, maps = pipe.landmarks_world()
            recorder.log_landmarks(pipe.frames_done, pts, maps, ids)
            recorder.close()
    return RunSummary(out, len(series.frames), n_maps, len(series.events), fps, state)


def _sequence_identity(seq: Sequence) -> dict[str, Any]:
    """What a checkpoint records of its sequence: path, number of frames, first and last timestamps."""
    times = [f.timestamp_s for f in seq.frames]
    return {
        "path": str(seq.path.resolve()),
        "n_frames": len(times),
        "first_s": times[0] if times else None,
        "last_s": times[-1] if times else None,
    }


def _check_resume(
    out: Path,
    saved: dict[str, Any] | None,
    identity: dict[str, Any],
    cfg: PipelineConfig | None,
    saved_cfg: PipelineConfig,
) -> None:
    """Refuse to resume a checkpoint on another sequence, or with a configuration other than its own."""
    if saved is not None and (
        saved["n_frames"] != identity["n_frames"]
        or saved["first_s"] != identity["first_s"]
        or saved["last_s"] != identity["last_s"]
    ):
        raise OutputError(
            out,
            f"the checkpoint belongs to another sequence ({saved['path']}, {saved['n_frames']} frames); "
            f"got {identity['path']} ({identity['n_frames']} frames): resume with the same input",
        )
    if cfg is not None and to_dict(cfg) != to_dict(saved_cfg):
        raise OutputError(
            out,
            "a resumed run keeps the configuration it was started with: drop --config/--set/--detector, "
            "or start a new run",
        )


def check_sequence_rectified(
    seq: Sequence, cfg: PipelineConfig, total: int, n_pairs: int = 3, min_matches: int = 15
) -> None:
    """Refuse a sequence whose (rectified) pairs are clearly not rectified, before anything is written.

    Region descriptors are matched without the row constraint on ``n_pairs`` pairs spread over the first
    ``total`` frames (:func:`vision_submaps.frontend.stereo.check_rectified`). Raw images declared rectified, or a wrong
    rig, put the matches far off their rows in every pair; the sequence is refused only when every conclusive
    pair (at least ``min_matches`` matches) says so, so that one pair of repetitive texture, whose matches
    without the row constraint can pair look-alike regions of other rows, cannot stop a good sequence.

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
        verdict = check_rectified(frame.left, frame.right, cfg.stereo, min_matches=min_matches, warn=False)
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


def _no_read_ahead() -> None:
    """No pair to read ahead (frames from the front-end cache)."""


@dataclass
class _Frame:
    index: int
    timestamp_s: float
    left: NDArray[np.uint8] | None
    right: NDArray[np.uint8] | None
    landmarks: StereoLandmarks | None = None
    n_regions: int = 0
    t_frontend_ms: float = 0.0
    scan: NDArray[np.float64] | None = None
    read_ahead: Callable[[], None] = _no_read_ahead  # start reading the next pair (after the front end)


def _frames(
    seq: Sequence,
    start: int,
    total: int,
    cache: str | Path | None,
    need_images: bool,
    prefetch: Callable[[NDArray[np.uint8]], object] | None = None,
) -> Generator[_Frame, None, None]:
    """The frames to process: cached front-end results where they exist, images (read ahead) otherwise.

    ``prefetch`` is given each pair's right image as soon as it has been read ahead (the front end's
    :meth:`~vision_submaps.frontend.stereo.StereoFrontend.prefetch`), unless that pair's front-end result is cached.
    Pairs read in the foreground (the first one) get none.
    """
    if cache is not None:
        Path(cache).mkdir(parents=True, exist_ok=True)
    refs = [r for r in seq.frames[start:total]]
    cached = [cache is not None and (Path(cache) / f"{r.index:06d}.npz").is_file() for r in refs]
    if all(cached) and not need_images:
        for ref in refs:
            lm, n_regions, ms, scan = read_landmarks_npz(Path(cache) / f"{ref.index:06d}.npz")  # type: ignore[arg-type]
            yield _Frame(ref.index, ref.timestamp_s, None, None, lm, n_regions, ms, scan)
        return

    in_cache = {ref.index for ref, hit in zip(refs, cached, strict=True) if hit}

    def then(frame: StereoFrame) -> None:
        if prefetch is not None and frame.index < total and frame.index not in in_cache:
            prefetch(frame.right)

    # The next pair is read in the background once the current one has been through the front end (the runner
    # calls ``read_ahead``): the front end keeps both cores busy, the later stages only one. Its right image then
    # goes to ``prefetch`` at once, so that its detection runs on the core the later stages leave idle.
    with seq.reader(start) as reader:
        for frame in reader:
            if frame.index >= total:
                break
            item = _Frame(
                frame.index,
                frame.timestamp_s,
                frame.left,
                frame.right,
                read_ahead=partial(reader.read_ahead, then),
            )
            if frame.index in in_cache:
                item.landmarks, item.n_regions, item.t_frontend_ms, item.scan = read_landmarks_npz(
                    Path(cache) / f"{frame.index:06d}.npz"  # type: ignore[arg-type]
                )
                reader.read_ahead(then)
            yield item


def read_run(results: str | Path) -> dict[str, Any]:
    """``run.json`` of a results folder."""
    return dict(read_json(Path(results) / "run.json"))
