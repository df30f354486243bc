"""Batch runs: many sequences × many configurations, each one ``run`` + ``evaluate``, on dask or locally.

The names below are imported on first use (PEP 562): the command line imports the engine and the plan reader
at start, and the evaluation (scikit-learn among others) only when a batch runs.
"""

from __future__ import annotations

from vision_submaps.core.lazy import lazy_exports

#: Public name -> the module of the package that defines it.
_EXPORTS = {
    "BatchResult": "batch",
    "run_batch": "batch",
    "Engine": "engine",
    "dask_available": "engine",
    "Plan": "plan",
    "PlanConfig": "plan",
    "SequenceSource": "plan",
    "Task": "plan",
    "config_id": "plan",
    "load_plan": "plan",
    "SCENARIOS": "sources",
    "default_worlds_dir": "sources",
    "worldgen_sequence": "sources",
    "summary_rows": "summary",
    "TaskResult": "tasks",
    "run_task": "tasks",
}

__all__ = sorted(_EXPORTS)

__getattr__ = lazy_exports(__name__, _EXPORTS)
