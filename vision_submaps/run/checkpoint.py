"""Checkpoints of a run, so that ``run --resume`` continues where an interrupted run stopped.

A checkpoint (``checkpoint.pkl`` in the results folder) holds the pipeline state, the run's series so far
and what identifies its sequence; it is written every ``run.checkpoint_every`` frames (atomically: a temporary
file replaced) and removed when the run finishes. A resumed run must use the same sequence and keep the
configuration it was started with.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

from vision_submaps.core.config import to_dict
from vision_submaps.core.errors import OutputError
from vision_submaps.datasets import Sequence

from .pipeline import Pipeline, PipelineConfig
from .recorder import RunSeries

CHECKPOINT_FILE = "checkpoint.pkl"


def sequence_identity(seq: Sequence) -> dict[str, Any]:
    """What a checkpoint records of its sequence: path, number of frames, first and last timestamps."""
    times = [f.timestamp_s for f in seq.frames]
    return {
        "path": str(seq.path.resolve()),
        "n_frames": len(times),
        "first_s": times[0] if times else None,
        "last_s": times[-1] if times else None,
    }


def check_resume(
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


class Checkpoints:
    """The checkpoint of one run in the results folder ``out`` on ``seq``."""

    def __init__(self, out: Path, seq: Sequence) -> None:
        self.out = out
        self.path = out / CHECKPOINT_FILE
        self.identity = sequence_identity(seq)

    def load(self, cfg: PipelineConfig | None) -> tuple[Pipeline, RunSeries]:
        """The pipeline and the series of the checkpoint, checked against the sequence and ``cfg``.

        Raises:
            OutputError: there is no checkpoint, or it belongs to another sequence or configuration.
        """
        if not self.path.is_file():
            raise OutputError(self.out, "nothing to resume: no checkpoint.pkl (run without --resume)")
        with self.path.open("rb") as f:
            saved = pickle.load(f)
        pipe: Pipeline = saved["pipeline"]
        series: RunSeries = saved["series"]
        check_resume(self.out, saved.get("sequence"), self.identity, cfg, pipe.cfg)
        return pipe, series

    @staticmethod
    def due(cfg: PipelineConfig, frame_index: int, total: int) -> bool:
        """True when a checkpoint is due after frame ``frame_index`` (never after the last of ``total``)."""
        return bool(
            cfg.run.checkpoint_every
            and (frame_index + 1) % cfg.run.checkpoint_every == 0
            and frame_index + 1 < total
        )

    def save(self, pipe: Pipeline, series: RunSeries) -> None:
        """Write the checkpoint (a temporary file, then replaced)."""
        tmp = self.path.with_suffix(".tmp")
        with tmp.open("wb") as f:
            pickle.dump(
                {"pipeline": pipe, "series": series, "sequence": self.identity},
                f,
                protocol=pickle.HIGHEST_PROTOCOL,
            )
        tmp.replace(self.path)

    def remove(self) -> None:
        """Remove the checkpoint of a finished run."""
        if self.path.is_file():
            self.path.unlink()
