"""Batch runs: many sequences × many configurations, each one ``run`` + ``evaluate``, on dask or locally."""

from vision_submaps.batch.batch import BatchResult, run_batch
from vision_submaps.batch.engine import Engine, dask_available
from vision_submaps.batch.plan import Plan, PlanConfig, SequenceSource, Task, config_id, load_plan
from vision_submaps.batch.sources import SCENARIOS, default_worlds_dir, worldgen_sequence
from vision_submaps.batch.summary import summary_rows
from vision_submaps.batch.tasks import TaskResult, run_task

__all__ = [
    "SCENARIOS",
    "BatchResult",
    "Engine",
    "Plan",
    "PlanConfig",
    "SequenceSource",
    "Task",
    "TaskResult",
    "config_id",
    "dask_available",
    "default_worlds_dir",
    "load_plan",
    "run_batch",
    "run_task",
    "summary_rows",
    "worldgen_sequence",
]
