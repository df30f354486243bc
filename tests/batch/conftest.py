"""One real dask LocalCluster (2 single-threaded worker processes) for the batch tests, and one batch of a
2 × 2 plan on it that several tests compare with."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.batch.plans import SEQUENCES, write_plan
from vision_submaps.batch.batch import BatchResult, run_batch
from vision_submaps.batch.engine import Engine
from vision_submaps.batch.plan import Task, load_plan


@pytest.fixture(scope="package")
def engine() -> Iterator[Engine[Any, Any]]:
    pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install -e '.[dev]')")
    with Engine[Any, Any](workers=2, dashboard=False) as e:
        assert e.kind == "dask" and len(e.client.scheduler_info()["workers"]) == 2
        yield e


@pytest.fixture(scope="package")
def plan_2x2(tmp_path_factory: pytest.TempPathFactory) -> list[Task]:
    plan = write_plan(tmp_path_factory.mktemp("plan"), SEQUENCES, ["default", "paper"])
    tasks = load_plan(plan).tasks()
    assert len(tasks) == 4
    return tasks


@pytest.fixture(scope="package")
def batch_2x2(
    plan_2x2: list[Task], engine: Engine[Task, Any], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, BatchResult]:
    out = tmp_path_factory.mktemp("batch")
    return out, run_batch(plan_2x2, out, engine)
