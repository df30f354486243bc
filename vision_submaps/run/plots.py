"""Figures of a run: similarity matrix (paper Fig. 2), Ncut and λ2 per frame (Fig. 4), top-down map (Fig. 6b).

Plain functions of arrays that write PNG files with matplotlib's non-interactive backend, and the cut plot
of a results folder (``plots/ncut_lambda2.png``), which ``evaluate`` redraws with the true transitions.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; never open a window

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from vision_submaps.areas.config import AreaConfig  # noqa: E402

from .results import read_run  # noqa: E402

Array = NDArray[np.float64]

_COLORS = plt.get_cmap("tab10")
_EVENT_LABEL = "area change"  # the top view's marker of an area change (its legend entry is sized apart)


def _save(fig: Figure, path: Path) -> Path:
    """Write a figure to ``path`` and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_similarity(
    path: str | Path, W: Array, labels: NDArray[np.int64] | None = None, title: str = ""
) -> Path:
    """Image of a similarity matrix W (n, n), rows ordered by label (then by first appearance), like Fig. 2.

    ``labels`` (n,): the side of each node (0, 1; -1 outside the partition, shown last); white lines separate
    the groups.
    """
    path = Path(path)
    n = W.shape[0]
    # Sides 0 and 1 first, nodes outside the partition (label -1) last.
    order = np.arange(n) if labels is None else np.lexsort((np.arange(n), labels, labels < 0))
    fig, ax = plt.subplots(figsize=(5.5, 5))
    im = ax.imshow(W[np.ix_(order, order)], cmap="viridis", vmin=0.0, vmax=1.0, interpolation="nearest")
    fig.colorbar(im, ax=ax, fraction=0.046, label="covisibility rate $CR_{ij}$")
    if labels is not None and n:
        cuts = np.flatnonzero(np.diff(labels[order])) + 0.5
        for c in cuts:
            ax.axhline(c, color="w", lw=0.8)
            ax.axvline(c, color="w", lw=0.8)
    ax.set_xlabel("landmark (ordered)")
    ax.set_ylabel("landmark (ordered)")
    ax.set_title(title or f"similarity matrix ({n} landmarks)")
    return _save(fig, path)


def plot_cut_series(
    path: str | Path,
    frames: NDArray[np.int64],
    ncut: Array,
    lambda2: Array,
    ncut_max: float,
    lambda2_max: float,
    events: NDArray[np.int64],
    true_transitions: NDArray[np.int64] | None = None,
    entries: NDArray[np.int64] | None = None,
    recognitions: NDArray[np.int64] | None = None,
) -> Path:
    """Ncut and λ2 of the best bisection per frame with the thresholds of Eq. (8), like Fig. 4.

    Args:
        path: output PNG.
        frames: (F,) frame indices.
        ncut: (F,) Ncut values (nan where the partition was not computed).
        lambda2: (F,) second generalized eigenvalues.
        ncut_max: Ncut threshold.
        lambda2_max: λ2 threshold.
        events: frames where an area change was decided (a split, or the re-entry of a closed map).
        true_transitions: optional true transition frames (dotted).
        entries: optional frames at which the detector dated the entries into new areas (dashed green),
            when they differ from the decision frames in ``events``.
        recognitions: optional frames where a young map was recognised as a closed map of the same place
            (dash-dotted grey): the active map changed, the area did not.
    """
    path = Path(path)
    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for a, values, thr, name in (
        (ax[0], ncut, ncut_max, "Ncut"),
        (ax[1], lambda2, lambda2_max, r"$\lambda_2$"),
    ):
        a.plot(frames, values, lw=1.0, color="C0")
        a.axhline(thr, color="C3", lw=1.0, ls="--", label=f"threshold {thr:g}")
        for e in events:
            a.axvline(e, color="C2", lw=1.2)
        if entries is not None:
            for e in np.setdiff1d(entries, events):
                a.axvline(e, color="C2", lw=1.0, ls="--")
        for e in recognitions if recognitions is not None else []:
            a.axvline(e, color="0.5", lw=1.0, ls="-.")
        if true_transitions is not None:
            for t in true_transitions:
                a.axvline(t, color="k", lw=1.0, ls=":")
        a.set_ylabel(name)
        a.set_ylim(bottom=0)
        a.grid(alpha=0.3)
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].set_xlabel("frame")
    title = "green: area change decided"
    if entries is not None and np.setdiff1d(entries, events).size:
        title += " (dashed: dated entry)"
    if recognitions is not None and len(recognitions):
        title += ", grey: closed map recognised (same area)"
    if true_transitions is not None:
        title += ", dotted: true transition"
    ax[0].set_title(title, fontsize=9)
    return _save(fig, path)


def plot_topdown(
    path: str | Path,
    landmarks_m: Array,
    landmark_maps: NDArray[np.int64],
    trajectory_m: Array,
    trajectory_maps: NDArray[np.int64],
    events: NDArray[np.int64] | None = None,
    axes: tuple[int, int] = (0, 2),
    true_trajectory_m: Array | None = None,
) -> Path:
    """Top-down map: landmarks coloured by local map and the trajectory, like Fig. 6b.

    Args:
        path: output PNG.
        landmarks_m: (L, 3) landmark positions in the run's world frame.
        landmark_maps: (L,) local-map id of each landmark.
        trajectory_m: (F, 3) camera centres.
        trajectory_maps: (F,) active local map per frame.
        events: frame indices (into the trajectory) where the local map changed.
        axes: which two coordinates span the ground plane (x and z for a camera-aligned world frame).
        true_trajectory_m: optional true camera centres in the same frame (grey).
    """
    path = Path(path)
    i, j = axes
    fig, ax = plt.subplots(figsize=(7, 6))
    if true_trajectory_m is not None and len(true_trajectory_m):
        ax.plot(true_trajectory_m[:, i], true_trajectory_m[:, j], color="0.6", lw=2.5, label="true path")
    for m in np.unique(np.concatenate([landmark_maps, trajectory_maps])) if len(trajectory_maps) else []:
        c = _COLORS(int(m) % 10)
        sel = landmark_maps == m
        ax.scatter(
            landmarks_m[sel, i], landmarks_m[sel, j], s=4, color=c, alpha=0.6, label=f"local map {int(m)}"
        )
        tsel = trajectory_maps == m
        ax.plot(
            np.where(tsel, trajectory_m[:, i], np.nan),
            np.where(tsel, trajectory_m[:, j], np.nan),
            color=c,
            lw=1.8,
        )
    if events is not None and len(events):
        ax.scatter(
            trajectory_m[events, i],
            trajectory_m[events, j],
            marker="*",
            s=160,
            color="k",
            zorder=5,
            label=_EVENT_LABEL,
        )
    # The world frame is the first camera's (OpenCV axes): x right, y down, z ahead.
    names = ("x: right", "y: down", "z: ahead")
    ax.set_xlabel(f"{names[i]} of the first camera (m)")
    ax.set_ylabel(f"{names[j]} of the first camera (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    legend = ax.legend(loc="best", fontsize=8)
    for handle, text in zip(legend.legend_handles, legend.get_texts(), strict=True):
        set_sizes = getattr(handle, "set_sizes", None)  # scatter handles: readable dots, a star not oversized
        if set_sizes is not None:
            set_sizes([80.0 if text.get_text() == _EVENT_LABEL else 20.0])
    ax.set_title("landmarks by local map and trajectory (top view)")
    return _save(fig, path)


def plot_cuts(
    out: Path,
    frames: NDArray[np.int64],
    ncut: NDArray[np.float64],
    lambda2: NDArray[np.float64],
    areas: AreaConfig,
    events: NDArray[np.int64],
    recognitions: NDArray[np.int64],
    entries: NDArray[np.int64],
    true_transitions: NDArray[np.int64] | None = None,
) -> Path:
    """``plots/ncut_lambda2.png`` (paper Fig. 4) of the results folder ``out`` with the thresholds of ``areas``."""
    return plot_cut_series(
        out / "plots" / "ncut_lambda2.png",
        frames,
        ncut,
        lambda2,
        areas.ncut_max,
        areas.lambda2_max,
        events,
        true_transitions,
        entries=entries,
        recognitions=recognitions,
    )


def plot_with_truth(results: str | Path, res: dict[str, Any], report: dict[str, Any]) -> Path | None:
    """Redraw ``plots/ncut_lambda2.png`` with the true transitions (dotted) once the truth is known.

    Args:
        results: the results folder.
        res: what :func:`vision_submaps.evaluation.results.read_results` returned for it.
        report: what :func:`vision_submaps.evaluation.evaluate.evaluate_results` returned for it.

    Returns:
        The plot, or None when the run wrote no plots (``run.plots`` false, or ``run_sequence(...,
        plots=False)``: no ``plots/ncut_lambda2.png``) or ``frames.csv`` has no ``ncut`` column.
    """
    out = Path(results)
    rows = res["rows"]
    if not (out / "plots" / "ncut_lambda2.png").is_file() or not rows or "ncut" not in rows[0]:
        return None
    areas = AreaConfig()
    if (out / "run.json").is_file():
        used = read_run(out).get("config", {}).get("areas", {})
        areas = replace(
            areas,
            ncut_max=float(used.get("ncut_max", areas.ncut_max)),
            lambda2_max=float(used.get("lambda2_max", areas.lambda2_max)),
        )
    return plot_cuts(
        out,
        res["frames"],
        np.array([float(r["ncut"]) for r in rows]),
        np.array([float(r["lambda2"]) for r in rows]),
        areas,
        np.array([d["decided_frame"] for d in report["decisions"]], dtype=np.int64),
        np.array(report["recognitions"], dtype=np.int64),
        np.array([d["entered_frame"] for d in report["decisions"]], dtype=np.int64),
        np.array([e["true_frame"] for e in report["transitions"]["per_transition"]], dtype=np.int64),
    )
