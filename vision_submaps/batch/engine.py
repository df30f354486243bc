"""Where the tasks run: a ``dask.distributed`` cluster, a local process pool without it, or this process.

:class:`Engine` maps one function over many items and hands each result back as it arrives:

* with ``dask.distributed`` installed (the ``batch`` extra): a ``LocalCluster`` of ``workers``
  single-threaded worker processes started and stopped with the engine, or the existing scheduler given as
  ``scheduler`` (``tcp://HOST:8786``, started with ``dask scheduler`` and ``dask worker``). A task whose
  worker dies (killed, out of memory) is given to another worker once (the scheduler's
  ``allowed-failures`` is 1 on a cluster the engine starts; an existing scheduler keeps its own setting);
  a second death fails it;
* without it: a ``concurrent.futures`` pool of ``workers`` processes (the same results; said once in the
  log); a killed process fails the tasks it held;
* ``workers=1`` and no scheduler: this process, one item after the other (no cluster to start).

The function must be importable by the workers (a module-level function of the package) and must not raise
for an item it can fail on: an error that reaches the engine (a worker that died twice, a function that
raised) is handed to ``on_error``, which makes the item's result from it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack
from multiprocessing import get_context
from typing import Any, Generic, TypeVar

from vision_submaps.core.errors import ConfigError

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

DASHBOARD_ADDRESS = ":8787"


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


class Engine(Generic[T, R]):
    """Runs ``fn(item, *args)`` for many items (see the module docstring); a context manager.

    Args:
        workers: worker processes of the local cluster or pool (ignored with ``scheduler``).
        scheduler: address of an existing dask scheduler.
        dashboard: serve the local cluster's dashboard (at :data:`DASHBOARD_ADDRESS`, another port when
            that one is taken).

    Attributes:
        kind: ``dask``, ``processes`` or ``serial``.
        dashboard_link: the cluster's dashboard, when there is one.
        note: one line saying what the tasks run on.
    """

    def __init__(self, workers: int = 2, scheduler: str | None = None, dashboard: bool = True) -> None:
        if workers < 1:
            raise ConfigError(f"workers must be >= 1, got {workers}")
        self.workers, self.scheduler, self.dashboard = workers, scheduler, dashboard
        self.kind = "serial" if workers == 1 and scheduler is None else "dask"
        if self.kind == "dask" and not dask_available():
            if scheduler is not None:
                raise ConfigError(
                    f"--scheduler {scheduler} needs dask.distributed: pip install 'vision-submaps[batch]'"
                )
            self.kind = "processes"
        self.dashboard_link: str | None = None
        self.note = ""
        self.client: Any = None
        self._pool: ProcessPoolExecutor | None = None
        self._stack = ExitStack()

    def __enter__(self) -> Engine[T, R]:
        if self.kind == "dask":
            self._start_dask()
        elif self.kind == "processes":
            self._pool = self._stack.enter_context(
                ProcessPoolExecutor(max_workers=self.workers, mp_context=get_context("spawn"))
            )
            self.note = (
                f"dask.distributed is not installed (pip install 'vision-submaps[batch]'): "
                f"a local pool of {self.workers} processes"
            )
            log.warning(self.note)
        else:
            self.note = "this process, one task after the other"
        return self

    def _start_dask(self) -> None:
        import dask
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            self.client = self._stack.enter_context(Client(self.scheduler))
            n = len(self.client.scheduler_info().get("workers", {}))
            self.note = f"the dask scheduler at {self.scheduler} ({n} worker(s) now)"
        else:
            self._stack.enter_context(dask.config.set({"distributed.scheduler.allowed-failures": 1}))
            cluster = self._stack.enter_context(
                LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=DASHBOARD_ADDRESS if self.dashboard else None,
                    silence_logs=logging.ERROR,
                )
            )
            self.client = self._stack.enter_context(Client(cluster))
            self.note = f"a local dask cluster of {self.workers} single-threaded worker processes"
        link = getattr(self.client, "dashboard_link", None)
        self.dashboard_link = str(link) if link and self.dashboard else None

    def __exit__(self, *exc: object) -> None:
        self._stack.close()
        self.client = self._pool = None

    def map(
        self,
        fn: Callable[..., R],
        items: Sequence[T],
        args: tuple[Any, ...] = (),
        on_error: Callable[[T, BaseException], R] | None = None,
        on_result: Callable[[int, R], None] | None = None,
    ) -> list[R]:
        """``[fn(item, *args) for item in items]``, computed by the engine's workers.

        Args:
            fn: a module-level function.
            items: its first arguments.
            args: the other arguments (the same for every item).
            on_error: the result of an item whose call did not return (default: the error is raised).
            on_result: told ``(index, result)`` of each item as it arrives (in the order they finish).

        Returns:
            The results in the order of ``items``.
        """
        results: dict[int, R] = {}
        for i, result in self._results(fn, items, args, on_error):
            results[i] = result
            if on_result is not None:
                on_result(i, result)
        return [results[i] for i in range(len(items))]

    def _results(
        self,
        fn: Callable[..., R],
        items: Sequence[T],
        args: tuple[Any, ...],
        on_error: Callable[[T, BaseException], R] | None,
    ) -> Iterator[tuple[int, R]]:
        def failed(i: int, exc: BaseException) -> tuple[int, R]:
            if on_error is None:
                raise exc
            return i, on_error(items[i], exc)

        if self.kind == "serial":
            for i, item in enumerate(items):
                try:
                    yield i, fn(item, *args)
                except Exception as exc:  # noqa: BLE001 - handed to on_error
                    yield failed(i, exc)
            return
        if self.kind == "dask":
            from distributed import as_completed as dask_completed

            futures = [self.client.submit(fn, item, *args, pure=False) for item in items]
            index = {f.key: i for i, f in enumerate(futures)}
            completed: Any = dask_completed(futures)
        else:
            assert self._pool is not None
            futures = [self._pool.submit(fn, item, *args) for item in items]
            index = {id(f): i for i, f in enumerate(futures)}
            completed = as_completed(futures)
        for future in completed:
            i = index[future.key if self.kind == "dask" else id(future)]
            try:
                yield i, future.result()
            except Exception as exc:  # noqa: BLE001 - handed to on_error
                yield failed(i, exc)
