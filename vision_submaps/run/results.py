"""The results folder of ``run``: written as the run goes, so an interruption loses nothing already processed.

Layout (all names fixed, documented in ``docs/results.md``)::

    RESULTS/frames.csv        one row per frame (columns: FRAME_COLUMNS), appended and flushed every frame
    RESULTS/trajectory.tum    T_world_cam of the rectified left camera per frame (TUM), appended every frame
    RESULTS/landmarks.ply     every landmark of every local map in the world frame (x, y, z, landmark_id,
                              local_map), written at the end and at every checkpoint
    RESULTS/local_maps.json   local maps (id, first/last frame, landmark ids, T_world_map) and the topological
                              edges (from, to, T_from_to, frame, kind)
    RESULTS/run.json          configuration, package version, input, totals, state (running/finished/interrupted)
    RESULTS/plots/            similarity.png, ncut_lambda2.png, map_topdown.png
    RESULTS/checkpoint.pkl    the pipeline state of the last checkpoint (for --resume)
"""

from __future__ import annotations

import io
import logging
import math
import shutil
from pathlib import Path
from typing import Any

from vision_submaps.core.errors import OutputError
from vision_submaps.core.formats import read_json

log = logging.getLogger(__name__)

FRAME_COLUMNS = (
    "frame",
    "timestamp_s",
    "n_regions",
    "n_stereo",
    "n_landmarks",
    "n_matched",
    "n_new",
    "n_removed",
    "vo_ok",
    "predicted_only",
    "recovered",
    "vo_keypoints",
    "vo_compass",
    "free_width_m",
    "n_graph_nodes",
    "ncut",
    "lambda2",
    "new_area",
    "event",
    "local_map",
    "t_frontend_ms",
    "t_map_ms",
    "t_areas_ms",
    "t_total_ms",
)


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


class ResultsWriter:
    """Stream ``frames.csv`` and ``trajectory.tum`` row by row (flushed), refuse to clobber a results folder.

    Args:
        out_dir: the results folder.
        overwrite: replace an existing folder.
        resume_from: when resuming, the number of frames already done: both streams are truncated to them.
    """

    def __init__(self, out_dir: str | Path, overwrite: bool = False, resume_from: int | None = None) -> None:
        self.out_dir = Path(out_dir)
        if resume_from is None:
            if self.out_dir.exists() and any(self.out_dir.iterdir()):
                if not overwrite:
                    raise OutputError(
                        self.out_dir, "output folder exists (use --overwrite to replace it, or --resume)"
                    )
                shutil.rmtree(self.out_dir)
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._frames = (self.out_dir / "frames.csv").open("w", newline="")
            self._frames.write(",".join(FRAME_COLUMNS) + "\n")
            self._traj = (self.out_dir / "trajectory.tum").open("w")
            self._traj.write("# timestamp tx ty tz qx qy qz qw  (T_world_cam, rectified left camera)\n")
        else:
            self._frames = self._truncate(self.out_dir / "frames.csv", resume_from, header_lines=1)
            self._traj = self._truncate(self.out_dir / "trajectory.tum", resume_from, header_lines=1)
        (self.out_dir / "plots").mkdir(exist_ok=True)

    @staticmethod
    def _truncate(path: Path, n_rows: int, header_lines: int) -> io.TextIOWrapper:
        if not path.is_file():
            raise OutputError(path, "cannot resume: file missing")
        lines = path.read_text().splitlines(keepends=True)
        keep = lines[: header_lines + n_rows]
        if len(keep) < header_lines + n_rows:
            raise OutputError(
                path, f"cannot resume: has {len(lines) - header_lines} rows, the checkpoint needs {n_rows}"
            )
        f = path.open("w", newline="")
        f.writelines(keep)
        f.flush()
        return f  # type: ignore[return-value]

    def add_frame(self, row: dict[str, Any], tum_line: str) -> None:
        """Append one frame (``row`` keyed by :data:`FRAME_COLUMNS`) and its pose line; flushed immediately."""
        self._frames.write(",".join(_fmt(row[c]) for c in FRAME_COLUMNS) + "\n")
        self._frames.flush()
        self._traj.write(tum_line + "\n")
        self._traj.flush()

    def close(self) -> None:
        """Close the streams."""
        for f in (self._frames, self._traj):
            if not f.closed:
                f.close()


def read_run(results: str | Path) -> dict[str, Any]:
    """``run.json`` of a results folder."""
    return dict(read_json(Path(results) / "run.json"))
