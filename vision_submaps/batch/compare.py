"""``compare`` on the batch engine: every method on every synthetic case, run and evaluated by its workers.

The runs of one case share its front end (``<case>/frontend-<hash>/``, see
:func:`~vision_submaps.evaluation.experiments.run_case`), which a run computes and caches only for the
frames that are not cached yet. So the work goes in two rounds: first one run per case and front-end
setting (they compute the caches, in parallel over the cases), then every other run (in parallel, reading
the caches). Each run does what the serial loop did, so the runs, ``compare.json`` and the order in which
``on_run`` hears of them are those of one loop over the cases and, in each, the methods.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from vision_submaps.core.formats import write_json
from vision_submaps.evaluation.experiments import CaseRun, frontend_key, method_config, run_case, summarise

from .engine import Engine

#: One run of ``compare``: (world, trajectory, method).
Job = tuple[str, str, str]


def compare(
    cases: list[tuple[str, str]],
    methods: list[str],
    out_root: Path,
    engine: Engine[Job, CaseRun],
    extra: Iterable[str] = (),
    on_run: Callable[[CaseRun], None] | None = None,
    render: dict[str, Any] | None = None,
) -> tuple[list[CaseRun], dict[str, dict[str, Any]]]:
    """Run and evaluate every method on every case on the engine (entered by the caller).

    Args:
        cases: (world, trajectory) pairs; one listed twice runs once.
        methods: names of :data:`~vision_submaps.evaluation.experiments.METHODS`; one listed twice runs once.
        out_root: the output folder (``<world>-<trajectory>/<method>/`` per run, ``compare.json``).
        engine: where the runs go.
        extra: overrides of every method's configuration.
        on_run: told each run, in the order of the cases and, in each, the methods.
        render: render options of the cases (:func:`~vision_submaps.evaluation.experiments.run_case`).

    Returns:
        The runs (in that order) and the per-method summary
        (:func:`~vision_submaps.evaluation.experiments.summarise`).

    Raises:
        ConfigError: an unknown method or setting (before anything runs); any error of a run.
    """
    extra = tuple(extra)
    keys = {m: frontend_key(method_config(m, extra)) for m in dict.fromkeys(methods)}
    jobs: list[Job] = [(w, t, m) for w, t in dict.fromkeys(cases) for m in keys]
    first: dict[tuple[str, str, str], int] = {}  # the run that fills each front-end cache
    for i, (w, t, m) in enumerate(jobs):
        first.setdefault((w, t, keys[m]), i)
    rounds = [sorted(first.values()), [i for i in range(len(jobs)) if i not in first.values()]]

    runs: dict[int, CaseRun] = {}
    told = 0

    def arrived(indices: list[int], k: int, run: CaseRun) -> None:
        """Run ``k`` of a round (``indices[k]`` of ``jobs``) is done."""
        nonlocal told
        runs[indices[k]] = run
        while told in runs:  # every earlier run is done too: told in the order of the serial loop
            if on_run is not None:
                on_run(runs[told])
            told += 1

    for indices in rounds:
        engine.map(
            _run_job,
            [jobs[i] for i in indices],
            args=(out_root, extra, render),
            on_result=functools.partial(arrived, indices),
        )
    ordered = [runs[i] for i in range(len(jobs))]
    summary = summarise(ordered)
    write_json(
        out_root / "compare.json",
        {
            "summary": summary,
            "runs": [
                {"method": r.method, "case": f"{r.world}/{r.trajectory}", "results": str(r.results)}
                for r in ordered
            ],
        },
    )
    return ordered, summary


def _run_job(job: Job, out_root: Path, extra: tuple[str, ...], render: dict[str, Any] | None) -> CaseRun:
    """One run of ``compare`` (what a worker executes)."""
    world, trajectory, method = job
    return run_case(world, trajectory, method, out_root, extra, render=render)
