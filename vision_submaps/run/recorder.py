"""What a run records of its frames, and the files made of it at every checkpoint and at the end.

Each frame's record goes to the streams of :class:`~vision_submaps.run.results.ResultsWriter` (``frames.csv``,
``trajectory.tum``) and, as a few floats, to the series the plots and ``run.json`` need. From the pipeline's
state and that series come ``landmarks.ply`` and ``local_maps.json`` (at every checkpoint and at the end),
``run.json`` (at the start and at the end) and the plots (at the end).
"""

from __future__ import annotations

import math
import platform
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vision_submaps import __version__
from vision_submaps.areas.topology import RECOGNISED_EVENT
from vision_submaps.core.config import to_dict
from vision_submaps.core.formats import format_tum_line, write_json, write_ply
from vision_submaps.datasets import Sequence

from .pipeline import FrameRecord, Pipeline, PipelineConfig
from .plots import plot_cuts, plot_similarity, plot_topdown
from .results import ResultsWriter


def is_recognition(row: dict[str, Any]) -> bool:
    """True for a ``frames.csv`` row where a young map was recognised as a closed one (not an area change)."""
    return bool(row["new_area"]) and row.get("event") == RECOGNISED_EVENT


class RunSeries:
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
            (self.recognitions if is_recognition(rec.row) else self.events).append(rec.frame)


class ResultsRecorder:
    """Records a run's frames into its results folder (see :mod:`vision_submaps.run.results`).

    Args:
        out: the results folder.
        seq: the sequence the run processes.
        pipe: the pipeline (new, or restored from a checkpoint).
        series: the series so far (empty, or restored from the checkpoint).
        writer: the open ``frames.csv`` and ``trajectory.tum`` streams.
        total: the number of frames the run processes.
    """

    def __init__(
        self, out: Path, seq: Sequence, pipe: Pipeline, series: RunSeries, writer: ResultsWriter, total: int
    ) -> None:
        self.out = out
        self.seq = seq
        self.pipe = pipe
        self.series = series
        self.writer = writer
        self.total = total

    def add(self, rec: FrameRecord) -> None:
        """One processed frame: its rows in ``frames.csv`` and ``trajectory.tum``, its values in the series."""
        self.writer.add_frame(rec.row, format_tum_line(rec.timestamp_s, rec.T_world_cam))
        self.series.add(rec)

    def close(self) -> None:
        """Close the streams."""
        self.writer.close()

    def write_maps(self) -> None:
        """``landmarks.ply`` and ``local_maps.json`` of the pipeline's current state."""
        pts, ids, maps = self.pipe.landmarks_world()
        write_ply(self.out / "landmarks.ply", pts, scalars={"landmark_id": ids, "local_map": maps})
        write_json(self.out / "local_maps.json", self.pipe.local_maps_json())

    def write_started(self) -> None:
        """``run.json`` of a run that has started."""
        self.write_run_json({"state": "running", "frames_total": self.total})

    def write_ended(self, state: str, fps: float, wall_time_s: float) -> None:
        """``run.json`` of a run that has ended (``state``: finished, interrupted or failed), with its totals."""
        s = self.series
        self.write_run_json(
            {
                "state": state,
                "frames_total": self.total,
                "frames_done": len(s.frames),
                "local_maps": len(set(s.maps)),
                "area_changes": len(s.events),
                "area_change_frames": s.events,
                "recognition_frames": s.recognitions,
                "fps": fps,
                "wall_time_s": wall_time_s,
            }
        )

    def write_run_json(self, extra: dict[str, Any]) -> None:
        """``run.json``: the package, the input, the rig, the configuration and ``extra``."""
        seq, pipe = self.seq, self.pipe
        data = {
            "package": "vision_submaps",
            "version": __version__,
            "python": platform.python_version(),
            "input": str(seq.path.resolve()),
            "layout": seq.layout,
            # The rectified rig the pipeline ran with; ``rectified_input`` says whether the recording was already
            # rectified (False: the pipeline rectified it with the rig's calibration).
            "rig": {**seq.rectified_rig.summary(), "rectified_input": seq.rig.is_rectified},
            "config": to_dict(pipe.cfg),
            # The frame rate, and the persistence the area detector runs with at that rate (AreaConfig.at_rate).
            "rate_hz": seq.rate_hz if math.isfinite(seq.rate_hz) else None,
            "persist_runs_at_rate": pipe.detector.config.persist_runs,
        }
        data.update(extra)
        write_json(self.out / "run.json", data)

    def write_plots(self) -> list[Path]:
        """``plots/``: Ncut and λ2 per frame, the top view of the map and, when the active map's covisibility
        graph has edges, its similarity matrix."""
        pipe, series, out, cfg = self.pipe, self.series, self.out, self.pipe.cfg
        plots = out / "plots"
        plots.mkdir(exist_ok=True)
        written = []
        frames = np.array(series.frames, dtype=np.int64)
        written.append(
            plot_cuts(
                out,
                frames,
                np.array(series.ncut),
                np.array(series.lambda2),
                cfg.areas,
                np.array(series.events, dtype=np.int64),
                np.array(series.recognitions, dtype=np.int64),
                np.array(
                    [e.entered_frame for e in pipe.topology.edges if e.kind != RECOGNISED_EVENT],
                    dtype=np.int64,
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
        similarity = _plot_similarity(pipe, plots / "similarity.png", cfg)
        if similarity is not None:
            written.append(similarity)
        return written


def _plot_similarity(pipe: Pipeline, path: Path, cfg: PipelineConfig) -> Path | None:
    """The similarity matrix of the active map's covisibility graph with its bisection (paper Fig. 2), or
    None when the graph has no edge."""
    sim = pipe.detector.graph.similarity()
    if not (len(sim.ids) and sim.W.nnz):
        return None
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
    return plot_similarity(path, W, labels, title)
