"""Experiments over the synthetic worlds: the one-command demo and the method comparison.

``compare`` (run on the batch engine by :func:`vision_submaps.batch.compare.compare`) runs every method on
every case (world/trajectory) with :func:`run_case`, evaluates each run against the world's ground truth
and aggregates per method (:func:`summarise`):

* **F1** of all true transitions of all cases pooled (matched / detected / true summed over cases),
* mean |error| in metres travelled and in frames over matched transitions,
* **false splits** summed over cases,
* **consistency**: for worlds run along several trajectories, the largest distance between the positions
  where the same door was detected (metres; lower is better; "n/a" when no door was detected twice),
* **loop**: whether every revisited area was re-entered (no extra local map for an area seen before).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.core.formats import write_json
from vision_submaps.run.pipeline import PipelineConfig
from vision_submaps.run.runner import run_sequence

from .config import EvaluationConfig
from .evaluate import evaluate_results
from .results import read_results
from .transitions import split_consistency
from .truth import read_truth

log = logging.getLogger(__name__)

#: Methods of ``compare``: name -> configuration overrides.
METHODS: dict[str, list[str]] = {
    "default": ["areas.detector=default"],
    "paper": ["areas.detector=paper"],
    "fixed_size": ["areas.detector=fixed_size"],
    "frame_spectral": ["areas.detector=frame_spectral"],
}

#: The demo's world and trajectory (the room → corridor case).
DEMO_CASE = ("office_corridor", "room_to_corridor")


@dataclass(frozen=True)
class CaseRun:
    """One method on one case: the rendered sequence, where its results are and its evaluation."""

    method: str
    world: str
    trajectory: str
    results: Path
    report: dict[str, Any]
    sequence: Path


def method_config(method: str, extra: Iterable[str] = ()) -> PipelineConfig:
    """The pipeline configuration of a method of :data:`METHODS` (plus extra overrides)."""
    if method not in METHODS:
        from vision_submaps.core.errors import ConfigError

        raise ConfigError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    return from_dict(PipelineConfig, apply_overrides({}, METHODS[method] + list(extra)))


def run_case(
    world: str,
    trajectory: str,
    method: str,
    out_root: Path,
    extra: Iterable[str] = (),
    progress: Callable[[int, int, float], None] | None = None,
    max_frames: int | None = None,
    render: dict[str, Any] | None = None,
) -> CaseRun:
    """Render (cached) a case, run one method on it and evaluate it against the world's truth.

    The results go to ``out_root/<world>-<trajectory>/<method>/``; ``render`` holds options of
    :func:`~vision_submaps.synthetic.generate.cached_sequence` (``frames``, ``stride``, ``camera``; default:
    the whole case as shipped).
    """
    from vision_submaps.synthetic.generate import cached_sequence

    seq = cached_sequence(world, trajectory, **(render or {}))
    case_dir = out_root / f"{world}-{trajectory}"
    cfg = method_config(method, extra)
    # The front end depends only on the frames and the stereo settings: computed once per case and stereo
    # configuration, then shared by every method.
    cache = case_dir / f"frontend-{frontend_key(cfg)}"
    out = case_dir / method
    run_sequence(
        seq, out, cfg, overwrite=True, progress=progress, max_frames=max_frames, frontend_cache=cache
    )
    report = evaluate_results(out, seq, EvaluationConfig())
    write_json(out / "evaluation.json", report)
    return CaseRun(method, world, trajectory, out, report, Path(seq))


def frontend_key(cfg: PipelineConfig) -> str:
    """A short hash of what the front end's output depends on (its settings and the package version): runs
    whose keys are equal may share one front-end cache (``run_sequence(..., frontend_cache=...)``)."""
    import hashlib
    import json

    from vision_submaps import __version__
    from vision_submaps.core.config import to_dict

    text = json.dumps(
        {
            "frontend": to_dict(cfg.frontend),
            "version": __version__,
            "cache_format": 2,  # 2: with the left image's thumbnail
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def loop_reentered(local_map: NDArray[np.int64], frame_areas: NDArray[np.str_]) -> bool | None:
    """Whether every area the camera comes back to is mapped again by the local map of its first visit.

    Args:
        local_map: (F,) active local map per frame (``frames.csv``).
        frame_areas: (F,) true area per frame.

    Returns:
        None when no area is visited twice; otherwise True when, for each revisited area, the local map
        active at the end of the last visit equals the one active at the end of the first visit and the
        camera was in another local map in between (it left and came back).
    """
    n = min(len(local_map), len(frame_areas))
    visits: list[tuple[str, int, int]] = []  # (area, first frame, last frame) of each visit
    for k in range(n):
        if visits and visits[-1][0] == frame_areas[k]:
            visits[-1] = (visits[-1][0], visits[-1][1], k)
        else:
            visits.append((str(frame_areas[k]), k, k))
    revisited = {a for a in {v[0] for v in visits} if sum(v[0] == a for v in visits) > 1}
    if not revisited:
        return None
    for area in revisited:
        mine = [v for v in visits if v[0] == area]
        first_map, last_map = local_map[mine[0][2]], local_map[mine[-1][2]]
        between = local_map[mine[0][2] + 1 : mine[-1][1]]
        if first_map != last_map or not np.any(between != first_map):
            return False
    return True


def _loop_ok(run: CaseRun) -> bool | None:
    truth = read_truth(run.sequence)
    if truth.frame_areas is None:
        return None
    return loop_reentered(read_results(run.results)["local_map"], truth.frame_areas)


def summarise(runs: list[CaseRun]) -> dict[str, dict[str, Any]]:
    """Aggregate the runs per method (see the module docstring)."""
    out: dict[str, dict[str, Any]] = {}
    for method in dict.fromkeys(r.method for r in runs):
        mine = [r for r in runs if r.method == method]
        n_true = sum(r.report["transitions"]["n_true"] for r in mine)
        n_det = sum(r.report["transitions"]["n_detected"] for r in mine)
        matched = sum(
            sum(e["detected_frame"] is not None for e in r.report["transitions"]["per_transition"])
            for r in mine
        )
        p = matched / n_det if n_det else (1.0 if n_true == 0 else 0.0)
        rc = matched / n_true if n_true else 1.0
        errs_m = [
            abs(e["error_m"])
            for r in mine
            for e in r.report["transitions"]["per_transition"]
            if e["error_m"] is not None
        ]
        errs_f = [
            abs(e["error_frames"])
            for r in mine
            for e in r.report["transitions"]["per_transition"]
            if e["error_frames"] is not None
        ]
        spreads = []
        for world in dict.fromkeys(r.world for r in mine):
            reps = [r.report for r in mine if r.world == world]
            if len(reps) < 2:
                continue
            cons = _door_consistency(reps)
            spreads += [v for v in cons.values() if v is not None]
        loops = [ok for ok in (_loop_ok(r) for r in mine) if ok is not None]
        out[method] = {
            "f1": 2 * p * rc / (p + rc) if p + rc else 0.0,
            "precision": p,
            "recall": rc,
            "mean_abs_error_m": float(np.mean(errs_m)) if errs_m else None,
            "median_abs_error_m": float(np.median(errs_m)) if errs_m else None,
            "mean_abs_error_frames": float(np.mean(errs_f)) if errs_f else None,
            "false_splits": sum(len(r.report["transitions"]["false_splits"]) for r in mine),
            "missed": sum(len(r.report["transitions"]["missed"]) for r in mine),
            "consistency_m": float(max(spreads)) if spreads else None,
            "loops_reentered": (all(loops) if loops else None),
            "cases": [f"{r.world}/{r.trajectory}" for r in mine],
        }
    return out


def _door_consistency(reports: list[dict[str, Any]]) -> dict[str, float | None]:
    """Spread of detection positions per door (transitions keyed by the unordered pair of areas)."""
    relabelled = []
    for rep in reports:
        rep2 = dict(rep)
        per = []
        for e in rep["transitions"]["per_transition"]:
            e2 = dict(e)
            a, b = sorted([str(e.get("from_area")), str(e.get("to_area"))])
            e2["from_area"], e2["to_area"] = a, b
            per.append(e2)
        rep2["transitions"] = {**rep["transitions"], "per_transition": per}
        relabelled.append(rep2)
    return {k: v["spread_m"] for k, v in split_consistency(relabelled).items()}
