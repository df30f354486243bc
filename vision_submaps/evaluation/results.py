"""Reading what ``run`` wrote into a results folder: the per-frame table, trajectory, local maps, ``run.json``.

The evaluation reads a results folder only through these functions, so a change of the results' files is
made here once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vision_submaps.core.errors import InputError
from vision_submaps.core.formats import read_csv, read_json, read_tum


def read_results(results: str | Path) -> dict[str, Any]:
    """Read what ``run`` wrote: frames.csv, trajectory.tum, local_maps.json (landmarks.ply when present).

    Returns:
        dict with ``frames``, ``timestamps_s``, ``new_area``, ``local_map``, ``event`` ((F,) arrays of the
        ``frames.csv`` columns; ``event`` is empty when the column is absent), ``rows`` (the raw rows), and
        when present ``traj_times_s`` and ``T_world_cam`` (trajectory.tum), ``local_maps``
        (local_maps.json) and ``landmarks`` (landmarks.ply columns).
    """
    results = Path(results)
    if not results.is_dir():
        raise InputError(results, "results folder not found")
    if not (results / "frames.csv").is_file():
        raise InputError(
            results, "empty results folder: frames.csv not found (run `vision-submaps run` first)"
        )
    rows = read_csv(results / "frames.csv", required=("frame", "timestamp_s", "new_area", "local_map"))
    if not rows:
        raise InputError(results / "frames.csv", "no frames")
    out: dict[str, Any] = {
        "frames": np.array([int(r["frame"]) for r in rows]),
        "timestamps_s": np.array([float(r["timestamp_s"]) for r in rows]),
        "new_area": np.array([int(r["new_area"]) for r in rows]),
        "local_map": np.array([int(r["local_map"]) for r in rows]),
        "event": np.array([r.get("event", "") for r in rows], dtype=str),
        "rows": rows,
    }
    traj = results / "trajectory.tum"
    if traj.is_file():
        out["traj_times_s"], out["T_world_cam"] = read_tum(traj)
    if (results / "local_maps.json").is_file():
        out["local_maps"] = read_json(results / "local_maps.json")
    ply = results / "landmarks.ply"
    if ply.is_file():
        from vision_submaps.core.formats import read_ply

        out["landmarks"] = read_ply(ply)
    return out


def read_run_json(results: Path) -> dict[str, Any]:
    """``run.json`` of a results folder, or {} when there is none (a folder written by other means)."""
    path = results / "run.json"
    return dict(read_json(path)) if path.is_file() else {}


def detector_name(run: dict[str, Any]) -> str | None:
    """The area detector of a run from its ``run.json`` (``config.areas.detector``; in files written before the
    baselines became area detectors, a baseline is ``config.method``); None when ``run.json`` does not say."""
    cfg = run.get("config", {})
    method = cfg.get("method")
    if method is not None and method != "spectral":
        return str(method)
    detector = cfg.get("areas", {}).get("detector")
    return None if detector is None else str(detector)
