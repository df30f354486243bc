"""Where the tasks run: a ``dask.distributed`` cluster, a local process pool without it, or this process.

:class:`Engine` maps one function over many items and hands each result back as it arrives:

* with ``dask.distributed`` installed (the ``batch`` extra): a ``LocalCluster`` of ``workers``
  single-threaded worker processes started and stopped with the engine, or the existing scheduler given as
  ``scheduler`` (``tcp://HOST:8786``, started with ``dask scheduler`` and ``dask worker``). A task whose
  worker dies (killed, out of memory) is given to another worker once (the scheduler's
  ``allowed-failures`` is 1 on a cluster the engine starts; an existing scheduler keeps its own setting);
  a second death fails it;
* without it: ``workers`` local processes (``concurrent.futures`` pools of one process each, so that a
  process that dies names the one task it was running; the same results; the fallback is logged once, when
  the engine starts). A task whose process dies is run once more in a new one (:data:`POOL_RETRIES`); a
  second death fails it;
* ``workers=1`` and no scheduler: this process, one item after the other (no cluster to start).

An item may wait for another one (``after``): it starts only once that one has finished, whatever its
outcome (a batch runs a sequence's front end once and lets the other configurations read it).

The function must be importable by the workers (a module-level function of the package) and must not raise
for an item it can fail on: an error that reaches the engine (a worker that died twice, a function that
raised) is handed to ``on_error``, which makes the item's result from it.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import ExitStack
from functools import partial
from multiprocessing import get_context
from typing import Any, Generic, TypeVar

from vision_submaps.core.errors import ConfigError

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

DASHBOARD_ADDRESS = ":8787"
#: How many times the local pool runs a task again after a process died while running it (as dask's
#: ``allowed-failures`` of the local cluster).
POOL_RETRIES = 1


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _outcome(
    i: int, call: Callable[[], R], failed: Callable[[int, BaseException], tuple[int, R]]
) -> tuple[int, R]:
    """``(i, call())``, or what ``failed`` makes of the error when the call raises."""
    try:
        return i, call()
    except Exception as exc:  # noqa: BLE001 - handed to on_error
        return failed(i, exc)


def _first_ready(queue: deque[int], waits: list[int | None], done: set[int]) -> int | None:
    """Take the first item of ``queue`` that waits for nothing, or for an item in ``done``; None if none is
    ready."""
    for i in queue:
        if waits[i] is None or waits[i] in done:
            queue.remove(i)
            return i
    return None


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

    Raises:
        ConfigError: ``workers`` < 1, ``scheduler`` without ``dask.distributed``, or (on entering) no
            scheduler at that address.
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
        self._pools: list[ProcessPoolExecutor | None] = []
        self._stack = ExitStack()

    def __enter__(self) -> Engine[T, R]:
        if self.kind == "dask":
            try:
                self._start_dask()
            except BaseException:
                self._stack.close()  # a cluster started before the client failed
                raise
        elif self.kind == "processes":
            self._pools = [None] * self.workers  # started on first use
            self.note = f"a local pool of {self.workers} processes"
            log.warning(
                "dask.distributed is not installed (pip install 'vision-submaps[batch]'): the tasks run on %s",
                self.note,
            )
        else:
            self.note = "this process, one task after the other"
        return self

    @staticmethod
    def _new_process() -> ProcessPoolExecutor:
        # spawn, not fork: a forked child would inherit the locks of the parent's threads.
        return ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"))

    def _start_dask(self) -> None:
        import dask
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            try:
                client = Client(self.scheduler)
            except (OSError, ValueError) as exc:  # no scheduler there, or not an address
                raise ConfigError(f"--scheduler {self.scheduler}: cannot connect ({exc})") from None
            self.client = self._stack.enter_context(client)
            n = len(self.client.scheduler_info().get("workers", {}))
            self.note = f"the dask scheduler at {self.scheduler} ({n} worker(s) now)"
        else:
            settings = {
                "distributed.scheduler.allowed-failures": 1,
                # dask gives its worker processes MALLOC_TRIM_THRESHOLD_=65536, which turns off glibc's
                # adaptive thresholds: every image-sized array is then mapped and unmapped afresh, and a
                # run is 25-50 % slower than in a plain process. None: the variable is not set.
                "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
            }
            self._stack.enter_context(dask.config.set(settings))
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
        for pool in self._pools:
            if pool is not None:
                pool.shutdown(cancel_futures=True)
        self.client, self._pools = None, []

    def map(
        self,
        fn: Callable[..., R],
        items: Sequence[T],
        args: tuple[Any, ...] = (),
        on_error: Callable[[T, BaseException], R] | None = None,
        on_result: Callable[[int, R], None] | None = None,
        after: Sequence[int | None] | None = None,
    ) -> list[R]:
        """``[fn(item, *args) for item in items]``, computed by the engine's workers.

        Args:
            fn: a module-level function.
            items: its first arguments.
            args: the other arguments (the same for every item).
            on_error: the result of an item whose call did not return (default: the error is raised).
            on_result: told ``(index, result)`` of each item as it arrives (in the order they finish).
            after: for each item, the index of an item that must have finished (either way) before it
                starts, or None; the items waited for must not wait themselves.

        Returns:
            The results in the order of ``items``.

        Raises:
            ConfigError: ``after`` has another length than ``items``, or names an item that waits itself.
        """
        waits: list[int | None] = list(after) if after is not None else [None] * len(items)
        if len(waits) != len(items) or any(
            j is not None and not (0 <= j < len(items) and waits[j] is None) for j in waits
        ):
            raise ConfigError(
                "after: one entry per item, each None or the index of an item that does not wait"
            )

        def failed(i: int, exc: BaseException) -> tuple[int, R]:
            if on_error is None:
                raise exc
            return i, on_error(items[i], exc)

        if self.kind == "serial":
            results = self._serial_results(fn, items, args, failed, waits)
        elif self.kind == "dask":
            results = self._dask_results(fn, items, args, failed, waits)
        else:
            results = self._pool_results(fn, items, args, failed, waits)
        out: dict[int, R] = {}
        for i, result in results:
            out[i] = result
            if on_result is not None:
                on_result(i, result)
        return [out[i] for i in range(len(items))]

    @staticmethod
    def _serial_results(
        fn: Callable[..., R],
        items: Sequence[T],
        args: tuple[Any, ...],
        failed: Callable[[int, BaseException], tuple[int, R]],
        waits: list[int | None],
    ) -> Iterator[tuple[int, R]]:
        queue = deque(range(len(items)))
        done: set[int] = set()
        # In list order, an item after the one it waits for; the items waited for never wait, so one is ready.
        while (i := _first_ready(queue, waits, done)) is not None:
            done.add(i)
            yield _outcome(i, partial(fn, items[i], *args), failed)

    def _dask_results(
        self,
        fn: Callable[..., R],
        items: Sequence[T],
        args: tuple[Any, ...],
        failed: Callable[[int, BaseException], tuple[int, R]],
        waits: list[int | None],
    ) -> Iterator[tuple[int, R]]:
        from distributed import as_completed

        index: dict[str, int] = {}

        def submit(i: int) -> Any:
            future = self.client.submit(fn, items[i], *args, pure=False)
            index[future.key] = i
            return future

        followers: dict[int, list[int]] = {}
        for i, j in enumerate(waits):
            if j is not None:
                followers.setdefault(j, []).append(i)
        pending = as_completed([submit(i) for i, j in enumerate(waits) if j is None])
        for future in pending:
            i = index[future.key]
            for k in followers.get(i, []):  # what waited for this item starts now, whatever its outcome
                pending.add(submit(k))
            yield _outcome(i, future.result, failed)

    def _pool_results(
        self,
        fn: Callable[..., R],
        items: Sequence[T],
        args: tuple[Any, ...],
        failed: Callable[[int, BaseException], tuple[int, R]],
        waits: list[int | None],
    ) -> Iterator[tuple[int, R]]:
        """The local processes' results, one task at a time in each; a dead process is replaced."""
        queue = deque(range(len(items)))
        runs = [0] * len(items)  # how many times each task was started
        finished: set[int] = set()
        running: dict[Future[R], tuple[int, int]] = {}  # -> (task, process)
        while queue or running:
            busy = {slot for _, slot in running.values()}
            for slot in (s for s in range(self.workers) if s not in busy):
                if (i := _first_ready(queue, waits, finished)) is None:
                    break
                running[self._submit(slot, fn, items[i], args)] = (i, slot)
                runs[i] += 1
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                i, slot = running.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as exc:
                    self._discard(slot)
                    if runs[i] > POOL_RETRIES:
                        finished.add(i)
                        yield failed(i, exc)
                    else:
                        log.warning("a worker process died while running a task: running it again")
                        queue.appendleft(i)
                except Exception as exc:  # noqa: BLE001 - handed to on_error
                    finished.add(i)
                    yield failed(i, exc)
                else:
                    finished.add(i)
                    yield i, result

    def _submit(self, slot: int, fn: Callable[..., R], item: T, args: tuple[Any, ...]) -> Future[R]:
        """``fn(item, *args)`` in process ``slot`` (started, or started again when it died idle)."""
        for _ in range(2):
            pool = self._pools[slot] or self._new_process()
            self._pools[slot] = pool
            try:
                return pool.submit(fn, item, *args)
            except BrokenProcessPool:
                self._discard(slot)
        raise BrokenProcessPool("cannot start a worker process")

    def _discard(self, slot: int) -> None:
        pool = self._pools[slot]
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        self._pools[slot] = None
