"""The engine without dask: a local process pool with the same results, said once, a dead process's task
run again once; and this process for one worker."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from tests.batch.workloads import WAITS, check_waits, die_on_one, fail_on_one, logged, square
from vision_submaps.batch import engine as engine_module
from vision_submaps.batch.engine import Engine
from vision_submaps.core.errors import ConfigError


@pytest.fixture
def without_dask(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine_module, "dask_available", lambda: False)


def _failure(item: int, exc: BaseException) -> int:
    return -1 if isinstance(exc, ValueError) else -2


@pytest.mark.usefixtures("without_dask")
def test_the_pool_gives_the_results_in_order_and_says_so_once(caplog: pytest.LogCaptureFixture) -> None:
    arrived: list[int] = []
    with caplog.at_level(logging.WARNING, logger=engine_module.__name__):
        with Engine[int, int](workers=2) as engine:
            assert engine.kind == "processes" and engine.note == "a local pool of 2 processes"
            assert engine.map(square, range(7), on_result=lambda i, r: arrived.append(i)) == [
                i * i for i in range(7)
            ]
            assert engine.map(fail_on_one, range(3), on_error=_failure) == [0, -1, 2]
            with pytest.raises(ValueError, match="one is refused"):
                engine.map(fail_on_one, range(3))
    assert sorted(arrived) == list(range(7))
    (record,) = caplog.records
    assert "dask.distributed is not installed" in record.getMessage()
    assert "a local pool of 2 processes" in record.getMessage()


@pytest.mark.usefixtures("without_dask")
def test_a_dead_pool_process_s_task_runs_again_once(tmp_path: Path) -> None:
    once, twice = tmp_path / "once", tmp_path / "twice"
    once.mkdir()
    twice.mkdir()
    with Engine[int, int](workers=2) as engine:
        assert engine.map(die_on_one, range(5), args=(str(once), 1), on_error=_failure) == [0, 1, 2, 3, 4]
        assert len(list(once.iterdir())) == 1
        # Dying twice fails the task alone; the pool goes on with the others.
        assert engine.map(die_on_one, range(5), args=(str(twice), 2), on_error=_failure) == [0, -2, 2, 3, 4]
        assert len(list(twice.iterdir())) == 2


def test_one_worker_is_this_process_and_bad_settings(without_dask: None) -> None:
    with Engine[int, int](workers=1) as engine:
        assert engine.kind == "serial" and engine.map(fail_on_one, range(3), on_error=_failure) == [0, -1, 2]
    with pytest.raises(ConfigError, match="workers must be >= 1"):
        Engine(workers=0)
    with pytest.raises(ConfigError, match=r"needs dask.distributed: pip install 'vision-submaps\[batch\]'"):
        Engine(workers=2, scheduler="tcp://localhost:8786")


def test_a_scheduler_that_is_not_there() -> None:
    dask = pytest.importorskip("dask", reason="dask.distributed is not installed")
    # distributed's defaults must be in dask's config before the override: a set() of a key whose section is
    # not there yet removes the whole section on exit, and every later cluster in this process fails.
    pytest.importorskip("distributed", reason="dask.distributed is not installed")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(ConfigError, match="--scheduler tcp://127.0.0.1:9: cannot connect"):
            with Engine[int, int](workers=2, scheduler="tcp://127.0.0.1:9"):
                pass


@pytest.mark.parametrize("workers", [1, 2])
def test_an_item_starts_after_the_one_it_waits_for(without_dask: None, workers: int, tmp_path: Path) -> None:
    with Engine[int, int](workers=workers) as engine:
        got = engine.map(logged, range(5), args=(str(tmp_path),), on_error=_failure, after=WAITS)
        # 4 waits for 3, which fails: it runs all the same.
        assert got == [0, 1, 2, -1, 4]
        check_waits(tmp_path, WAITS)
        with pytest.raises(ConfigError, match="one entry per item"):
            engine.map(square, range(3), after=[None, 0])
        with pytest.raises(ConfigError, match="an item that does not wait"):
            engine.map(square, range(3), after=[None, 0, 1])
