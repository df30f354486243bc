"""Replay area detectors over cached front-end + mapper outputs: the project's cases, its validation worlds,
worldgen's V1–V6 and EuRoC V1_01 micro.

The expensive part of a run (regions, descriptors, stereo, EKF) does not depend on the area detector until the
first split. ``build`` runs it once per case with no area detection and saves, per frame, what the detector
sees (matched ids, the map's ids and world positions, the camera pose, removed ids, the range scan) plus every
landmark's descriptor, to ``<cache>/<case>.npz``. ``table`` replays any detector over those files in seconds
and scores it with :func:`vision_submaps.evaluation.transitions.match_transitions` (tolerance 1 m of true
travel); ``ablate`` replays named variants (each a set of ``AreaConfig`` overrides) and prints one line per
variant with the totals of each renderer. Free-space settings (``freespace.*``) are honoured: the free widths
are then recomputed from the stored scans and poses.

Replay approximation: after a replayed split the landmarks closed with the old local map are no longer
matched (as in the pipeline, where the mapper drops them); the pipeline would instead create new landmarks
for re-observed old-area surfaces, which the cache cannot provide. Revisits go through
:class:`vision_submaps.areas.topology.TopologicalMap` with the cached descriptors, as in ``pipeline.py``.
Decisions are verified with full runs (``validate_worlds.py``).

Usage:
    python benchmarks/replay_areas.py build [--frontend-root DIR] [CASE ...]   # CASE: world/trajectory, V1.., euroc
    python benchmarks/replay_areas.py table [--detector NAME ...] [--set KEY=VALUE ...] [--markdown]
    python benchmarks/replay_areas.py ablate NAME:KEY=VALUE,KEY=VALUE ... [--markdown]   # NAME: alone = defaults

``--frontend-root`` is the ``--out`` folder of ``validate_worlds.py``: its per-case front-end caches are read
(and extended) instead of running the front end again. The cache folder is ``$VISION_SUBMAPS_REPLAY`` (default
``/tmp/vision_submaps_replay``).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vision_submaps.areas.baselines import make_baseline
from vision_submaps.areas.config import AreaConfig, BaselineConfig, FreeSpaceConfig
from vision_submaps.areas.freespace import FreeSpace
from vision_submaps.areas.inputs import AreaInput
from vision_submaps.areas.registry import make_area_detector
from vision_submaps.areas.topology import TopologicalMap
from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.evaluation import EvaluationConfig, match_transitions, read_truth

sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate_worlds import (  # noqa: E402
    SCENARIOS,
    VALIDATION_WORLDS,
    default_worlds_dir,
    validation_cases,
    worldgen_case,
)

CACHE = Path(os.environ.get("VISION_SUBMAPS_REPLAY", "/tmp/vision_submaps_replay"))
#: The real static sequence (shared data folder, as the tests find it: $VISION_SUBMAPS_DATA or ../shared/data).
EUROC = (
    Path(os.environ.get("VISION_SUBMAPS_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    / "sequences"
    / "euroc_v101_micro"
)


def _case_names() -> list[str]:
    """The project's cases, its validation worlds, EuRoC V1_01 micro and worldgen's V1–V6."""
    from vision_submaps.synthetic.generate import list_cases

    return [
        *(f"{c.world}/{c.trajectory}" for c in list_cases()),
        *(f"validation:{w}" for w in VALIDATION_WORLDS),
        "euroc",
        *SCENARIOS,
    ]


def _renderer(case: str) -> str:
    if case in SCENARIOS:
        return "worldgen"
    if case == "euroc":
        return "real"
    return "validation" if case.startswith("validation:") else "project"


def _sequence_path(case: str) -> tuple[str, Path]:
    """The case's key in ``validate_worlds.py`` (its output folder) and its sequence folder."""
    if case == "euroc":
        return "euroc", EUROC
    if case in SCENARIOS:
        return case, worldgen_case(case, default_worlds_dir(), jobs=2).path
    if case.startswith("validation:"):
        c = validation_cases([case.split(":", 1)[1]])[0]
        return c.key, c.path
    from vision_submaps.synthetic.generate import cached_sequence

    world, traj = case.split("/")
    return case, Path(cached_sequence(world, traj))


def _cache_file(case: str) -> Path:
    return CACHE / (case.replace("/", "-").replace(":", "-") + ".npz")


def build(case: str, frontend_root: Path | None = None) -> Path:
    """Run front end + mapper (no area detection) over one case and save the detector's inputs, the range
    scans and the free widths along the mapper's poses, as the pipeline computes them. With
    ``frontend_root``, front-end results are read from (and added to) ``validate_worlds.py``'s cache there."""
    from vision_submaps.core.geometry import transform_points
    from vision_submaps.datasets.sequence import open_sequence
    from vision_submaps.evaluation.experiments import frontend_key
    from vision_submaps.run.frames import cache_file, read_cached, write_cached
    from vision_submaps.run.pipeline import Pipeline, PipelineConfig, RunConfig

    key, seq_path = _sequence_path(case)
    seq = open_sequence(seq_path)
    cfg = PipelineConfig(run=RunConfig(checkpoint_every=0))
    fe_cache = (
        frontend_root / key.replace("/", "-") / f"frontend-{frontend_key(cfg)}" if frontend_root else None
    )
    pipe = Pipeline(seq.rectified_rig, cfg)
    matched, map_ids, map_pts, removed, stamps, poses, scans = [], [], [], [], [], [], []
    free: list[float] = []
    fs = FreeSpace(pipe.cfg.areas.freespace)
    desc: dict[int, np.ndarray] = {}
    t0 = time.perf_counter()
    reused = 0
    try:
        for fr in seq:
            if fe_cache is not None and cache_file(fe_cache, fr.index).is_file():
                fe = read_cached(fe_cache, fr.index)
                reused += 1
            else:
                fe = pipe.front_end(fr.left, fr.right, fr.index)
                if fe_cache is not None:
                    write_cached(fe_cache, fr.index, fe)
            mf = pipe.mapper.process(fr.index, fr.timestamp_s, fe.landmarks)
            free.append(fs.update(fe.scan, mf.T_world_cam, mf.T_world_cam[:3, 1]))
            scans.append(np.zeros((0, 3)) if fe.scan is None else np.asarray(fe.scan, dtype=np.float32))
            lm = pipe.mapper.landmarks()
            pts = (
                transform_points(pipe.mapper.T_world_map, lm.position_map_m)
                if len(lm.ids)
                else np.zeros((0, 3))
            )
            for i, d in zip(lm.ids.tolist(), lm.descriptor, strict=True):
                if i not in desc:
                    desc[i] = np.asarray(d, dtype=np.float32)
            matched.append(np.asarray(mf.matched_ids, dtype=np.int64))
            map_ids.append(np.asarray(lm.ids, dtype=np.int64))
            map_pts.append(np.asarray(pts, dtype=np.float64))
            removed.append(np.asarray(mf.removed_ids, dtype=np.int64))
            poses.append(np.asarray(mf.T_world_cam, dtype=np.float64))
            stamps.append(fr.timestamp_s)
            if fr.index % 200 == 0:
                print(f"{case}: frame {fr.index} ({time.perf_counter() - t0:.0f} s)", flush=True)
    finally:
        pipe.close()

    def ptr(chunks: list[np.ndarray]) -> np.ndarray:
        return np.concatenate([[0], np.cumsum([len(c) for c in chunks])]).astype(np.int64)

    did = np.array(sorted(desc), dtype=np.int64)
    CACHE.mkdir(parents=True, exist_ok=True)
    out = _cache_file(case)
    np.savez_compressed(
        out,
        sequence=str(seq_path),
        matched=np.concatenate(matched),
        matched_ptr=ptr(matched),
        map_ids=np.concatenate(map_ids),
        map_pts=np.concatenate(map_pts),
        map_ptr=ptr(map_ids),
        removed=np.concatenate(removed),
        removed_ptr=ptr(removed),
        scan=np.concatenate(scans).astype(np.float32),
        scan_ptr=ptr(scans),
        has_scan=np.array([s.size > 0 for s in scans]),
        T_world_cam=np.array(poses),
        timestamps=np.array(stamps),
        desc_ids=did,
        desc=np.array([desc[i] for i in did.tolist()], dtype=np.float32).reshape(len(did), -1),
        width=np.array(free, dtype=np.float64),
    )
    print(
        f"{case}: {len(poses)} frames ({reused} front ends reused) in {time.perf_counter() - t0:.0f} s -> {out}",
        flush=True,
    )
    return out


class Replay:
    """The cached per-frame detector inputs of one case."""

    def __init__(self, path: Path) -> None:
        z = np.load(path)
        self.sequence = Path(str(z["sequence"]))
        self._z = {k: z[k] for k in z.files}
        self.poses = self._z["T_world_cam"]  # (F, 4, 4) the mapper's camera poses
        self.n_frames = int(self.poses.shape[0])
        self.desc_ids = self._z["desc_ids"]
        self.desc = self._z["desc"]
        self.width = self._z["width"] if "width" in self._z else np.full(self.n_frames, np.nan)

    def _get(self, name: str, f: int) -> np.ndarray:
        p = self._z[name + "_ptr"]
        return self._z[name][p[f] : p[f + 1]]

    def frame(self, f: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(matched_ids, map_ids, map_points_world, removed_ids) of frame ``f``."""
        return self._get("matched", f), self._map_ids(f), self._map_pts(f), self._get("removed", f)

    def _map_ids(self, f: int) -> np.ndarray:
        p = self._z["map_ptr"]
        return self._z["map_ids"][p[f] : p[f + 1]]

    def _map_pts(self, f: int) -> np.ndarray:
        p = self._z["map_ptr"]
        return self._z["map_pts"][p[f] : p[f + 1]]

    def scan(self, f: int) -> np.ndarray | None:
        """Frame ``f``'s range scan in the camera frame, or None on frames without one."""
        return self._get("scan", f) if bool(self._z["has_scan"][f]) else None

    def widths(self, cfg: FreeSpaceConfig) -> tuple[np.ndarray, np.ndarray]:
        """Free widths at the camera per frame with the free-space settings ``cfg``, and their lower bounds
        (:attr:`FreeSpace.lower_m`), from the stored scans."""
        fs = FreeSpace(cfg)
        width, lower = np.full(self.n_frames, np.nan), np.full(self.n_frames, np.nan)
        for f in range(self.n_frames):
            width[f] = fs.update(self.scan(f), self.poses[f], self.poses[f][:3, 1])
            lower[f] = fs.lower_m
        return width, lower

    def descriptors(self, ids: np.ndarray) -> np.ndarray:
        pos = np.clip(np.searchsorted(self.desc_ids, ids), 0, max(len(self.desc_ids) - 1, 0))
        return self.desc[pos]


#: The settings the graph, its bisection and the candidate cuts depend on (the evidence tests do not change them).
_GRAPH_FIELDS = (
    "detector",
    "partition_every",
    "min_graph_nodes",
    "min_cluster_size",
    "keep_counts",
    "view_window",
    "max_depth",
    "spectral",
)


def _share_partitions(det: Any, memo: dict[tuple[Any, ...], Any], cfg: AreaConfig) -> None:
    """Let ``det`` reuse the bisections and candidate cuts of earlier replays of the same case.

    Until two variants split differently, their graphs are the same frame by frame: the eigen-solves of one
    serve the other. The key is the graph settings, the frame and the history of restarts (frame and carried
    landmarks), so a variant whose history differs computes its own. Only the fields the decision reads are
    kept of a candidate (the similarity matrix is dropped).
    """
    static = tuple(repr(getattr(cfg, f)) for f in _GRAPH_FIELDS)
    history: list[tuple[int, bytes]] = []
    current = [-1]
    update, restart, bisect_, candidates = det.update, det.restart, det._bisect, det._candidates

    def key(kind: str) -> tuple[Any, ...]:
        return (static, current[0], tuple(history), kind)

    def shared_update(inp: AreaInput) -> Any:
        current[0] = inp.frame
        return update(inp)

    def shared_restart(frame: int, landmark_ids: Any, keep_counts: bool | None = None) -> None:
        history.append((frame, np.sort(np.asarray(landmark_ids, dtype=np.int64)).tobytes()))
        restart(frame, landmark_ids, keep_counts)

    def shared_bisect(sim: Any) -> Any:
        k = key("bisect")
        if k not in memo:
            bis = bisect_(sim)
            memo[k] = (bis, dict(det._last_fiedler))
        bis, fiedler = memo[k]
        det._last_fiedler = dict(fiedler)
        return bis

    def shared_candidates(*args: Any) -> Any:
        k = key("candidates")
        if k not in memo:
            memo[k] = [replace(c, sim=None, bisection=None) for c in candidates(*args)]
        return iter(memo[k])

    det.update, det.restart, det._bisect, det._candidates = (
        shared_update,
        shared_restart,
        shared_bisect,
        shared_candidates,
    )


def replay(
    rep: Replay,
    detector: str,
    area_cfg: AreaConfig | None = None,
    memo: dict[tuple[Any, ...], Any] | None = None,
) -> dict[str, Any]:
    """Run one detector over a cached case, with the pipeline's transition/revisit logic; split frames etc.

    ``memo``: a dict shared by replays of the same case, whose bisections later replays reuse while their
    graph is the same (:func:`_share_partitions`)."""
    cfg = area_cfg or AreaConfig()
    if detector in ("fixed_size", "frame_spectral"):
        det: Any = make_baseline(detector, cfg, BaselineConfig())
    else:
        cfg = replace(cfg, detector=detector)
        det = make_area_detector(cfg)
        if memo is not None:
            _share_partitions(det, memo, cfg)
    topo = TopologicalMap(cfg.revisit)
    closed: set[int] = set()  # landmarks that left with a closed local map
    events: list[tuple[int, str]] = []
    entered: dict[int, int] = {}  # decision frame -> estimated frame of entry into the new area
    t_total = 0.0
    width, lower = rep.widths(cfg.freespace)
    for f in range(rep.n_frames):
        matched, ids, pts, removed = rep.frame(f)
        if closed:
            keep = ~np.isin(ids, list(closed))
            ids, pts = ids[keep], pts[keep]
            matched = matched[np.isin(matched, ids)]
        topo.observe(f, matched)
        t0 = time.perf_counter()
        d = det.update(
            AreaInput(
                f,
                matched,
                ids,
                pts,
                rep.poses[f][:3, 3],
                removed,
                cam_down_world=rep.poses[f][:3, 1],  # as the pipeline passes them
                free_width_m=float(width[f]),
                free_width_lower_m=float(lower[f]),
            )
        )
        t_total += time.perf_counter() - t0
        if not d.split:
            continue
        carry = np.intersect1d(d.new_map_ids, ids)
        leaving = ~np.isin(ids, carry)
        now = np.isin(ids, matched)
        ev = topo.transition(
            f,
            ids[leaving],
            rep.descriptors(ids[leaving]),
            pts[leaving],
            carry,
            rep.descriptors(ids[now]),
            pts[now],
            np.eye(4),
        )
        closed.update(ids[leaving].tolist())
        if ev.kind == "revisit":
            # Re-entered a closed map: its landmarks (those still in the cached map) are live again.
            back = set(topo.active.landmark_ids.tolist())
            closed.difference_update(back)
            det.restart(f, np.intersect1d(topo.active.landmark_ids, ids))
            events.append((f, f"reenter{ev.active_map_id}"))
        else:
            det.restart(f, carry)
            events.append((f, f"new{ev.active_map_id}"))
        if d.entered_frame >= 0:
            entered[f] = d.entered_frame
    # Scored like ``evaluate``: at the dated entry of each split.
    events = [(entered.get(f, f), k) for f, k in events]
    return {"events": events, "ms_per_frame": 1e3 * t_total / max(rep.n_frames, 1), "n_maps": len(topo.maps)}


def score(rep: Replay, events: list[tuple[int, str]]) -> dict[str, Any]:
    has_truth = (rep.sequence / "groundtruth").is_dir() or (rep.sequence / "areas.csv").is_file()
    truth = read_truth(rep.sequence) if has_truth else None
    det = np.array([f for f, _ in events], dtype=np.int64)
    if truth is None:
        return {"true": [], "per": [], "false": det.tolist(), "f1": 1.0 if det.size == 0 else 0.0}
    true = np.array([t[0] for t in truth.transitions], dtype=np.int64)
    m = match_transitions(det, true, truth.travelled_m, EvaluationConfig())
    return {
        "true": true.tolist(),
        "per": m["per_transition"],
        "false": m["false_splits"],
        "f1": m["f1"],
        "median": m["median_abs_error_m"],
        "travelled": truth.travelled_m,
    }


def _replay_case(job: tuple[str, list[tuple[str, dict[str, Any]]]]) -> list[dict[str, Any]]:
    """Replay every (detector, overrides) of ``job`` over one case and score each (a worker's task); the
    replays share their bisections while their graphs agree."""
    case, variants = job
    rep = Replay(_cache_file(case))
    memo: dict[tuple[Any, ...], Any] = {}
    rows = []
    for detector, overrides in variants:
        r = replay(rep, detector, from_dict(AreaConfig, overrides), memo)
        s = score(rep, r["events"])
        errs = [p["error_m"] for p in s["per"] if p.get("detected_frame") is not None]
        rows.append(
            {
                "case": case,
                "renderer": _renderer(case),
                "detector": detector,
                "true": s["true"],
                "errors": errs,
                "false": len(s["false"]),
                "events": r["events"],
                "ms": r["ms_per_frame"],
            }
        )
    return rows


def _cases_built(only: list[str] | None = None) -> list[str]:
    cases = []
    for case in _case_names():
        if only and case not in only and _renderer(case) not in only:
            continue
        if _cache_file(case).is_file():
            cases.append(case)
        else:
            print(f"(no cache for {case}; run build)", file=sys.stderr)
    return cases


def _replay_all(
    cases: list[str], variants: list[tuple[str, dict[str, Any]]], processes: int
) -> list[dict[str, Any]]:
    """Rows of every variant × case, variant-major."""
    jobs = [(c, variants) for c in cases]
    if processes <= 1:
        per_case = [_replay_case(j) for j in jobs]
    else:
        pool = multiprocessing.get_context("spawn").Pool(processes)
        try:
            per_case = pool.map(_replay_case, jobs, chunksize=1)
        finally:
            pool.close()
            pool.join()
    return [per_case[c][v] for v in range(len(variants)) for c in range(len(cases))]


def _totals(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Found, true, detected, false splits, F1 and median |error| pooled over rows."""
    found = sum(len(r["errors"]) for r in rows)
    true = sum(len(r["true"]) for r in rows)
    detected = sum(len(r["events"]) for r in rows)
    p = found / detected if detected else 1.0
    rec = found / true if true else 1.0
    f1 = 2 * p * rec / (p + rec) if p + rec > 0 else 0.0
    errs = [abs(e) for r in rows for e in r["errors"]]
    med = float(np.median(errs)) if errs else float("nan")
    false = sum(r["false"] for r in rows)
    return {"found": found, "true": true, "detected": detected, "false": false, "f1": f1, "median": med}


RENDERERS = ("project", "validation", "worldgen", "real")


def table(detectors: list[str], markdown: bool, overrides: dict[str, Any], processes: int) -> None:
    """Every case × detector: the split frames, the error of each found transition, the false splits."""
    cases = _cases_built()
    rows = _replay_all(cases, [(d, overrides) for d in detectors], processes)
    if markdown:
        print(
            "| case | detector | true transitions | split frames (r: re-entry) | error (m) | false splits | ms/frame |"
        )
        print("|---|---|---|---|---|---|---|")
    for r in rows:
        err_txt = ", ".join(f"{e:+.2f}" for e in r["errors"]) or "-"
        missed = len(r["true"]) - len(r["errors"])
        if missed:
            err_txt += f" ({missed} missed)"
        ev_txt = ", ".join(f"{f}{'r' if k.startswith('reenter') else ''}" for f, k in r["events"])
        if markdown:
            print(
                f"| {r['case']} | {r['detector']} | {r['true']} | [{ev_txt}] | {err_txt} | {r['false']} "
                f"| {r['ms']:.1f} |"
            )
        else:
            print(
                f"{r['case']:32s} {r['detector']:15s} true {r['true']!s:16s} splits [{ev_txt}] err {err_txt} "
                f"false {r['false']} ({r['ms']:.1f} ms/frame)"
            )
    print()
    for name in detectors:
        for renderer in (*RENDERERS, None):
            part = [r for r in rows if r["detector"] == name and renderer in (None, r["renderer"])]
            if not part:
                continue
            t = _totals(part)
            print(
                f"{name:15s} {renderer or 'all':10s}: found {t['found']}/{t['true']}, {t['detected']} detected, "
                f"{t['false']} false, F1 {t['f1']:.3f}, median |err| {t['median']:.2f} m"
            )


def _variant(text: str) -> tuple[str, dict[str, Any]]:
    """``NAME:KEY=VALUE,KEY=VALUE`` (or ``NAME`` alone: the defaults) -> (name, overrides)."""
    name, _, sets = text.partition(":")
    return name, apply_overrides({}, [kv for kv in sets.split(",") if kv])


def ablate(
    variants: list[str], markdown: bool, processes: int, detector: str, only: list[str] | None = None
) -> None:
    """One line per variant: per renderer found/true and false splits, and F1 over all cases."""
    cases = _cases_built(only)
    named = [_variant(v) for v in variants]
    rows = _replay_all(cases, [(detector, o) for _, o in named], processes)
    per = len(cases)
    head = [
        "variant",
        *(f"{r} found/true, false" for r in RENDERERS),
        "all F1",
        "median |err| (m)",
        "cases lost",
    ]
    if markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
    base: list[dict[str, Any]] | None = None
    for i, (name, _) in enumerate(named):
        part = rows[i * per : (i + 1) * per]
        cells = []
        for renderer in RENDERERS:
            t = _totals([r for r in part if r["renderer"] == renderer])
            cells.append(f"{t['found']}/{t['true']}, {t['false']}")
        t = _totals(part)
        # Cases where this variant finds fewer transitions or makes more false splits than the first one.
        lost = []
        if base is not None:
            for a, b in zip(base, part, strict=True):
                if len(b["errors"]) < len(a["errors"]) or b["false"] > a["false"]:
                    lost.append(a["case"])
        else:
            base = part
        cells += [f"{t['f1']:.3f}", f"{t['median']:.2f}", ", ".join(lost) or "-"]
        if markdown:
            print("| " + " | ".join([name, *cells]) + " |")
        else:
            print(f"{name:28s} " + " | ".join(cells), flush=True)


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="run front end + mapper once per case and cache the detector's inputs")
    b.add_argument("cases", nargs="*")
    b.add_argument("--frontend-root", type=Path, default=None, help="validate_worlds.py's --out folder")
    t = sub.add_parser("table", help="replay detectors over every cached case")
    t.add_argument("--detector", action="append", default=[])
    t.add_argument("--set", action="append", default=[], dest="settings", help="an AreaConfig KEY=VALUE")
    t.add_argument("--markdown", action="store_true")
    t.add_argument("--jobs", type=int, default=2)
    a = sub.add_parser("ablate", help="replay named variants of one detector and print one line per variant")
    a.add_argument("variants", nargs="+", help="NAME:KEY=VALUE,KEY=VALUE (NAME alone: the defaults)")
    a.add_argument("--detector", default="default")
    a.add_argument("--markdown", action="store_true")
    a.add_argument("--jobs", type=int, default=2)
    a.add_argument(
        "--cases", default="", help="comma list of cases or renderers (project, validation, worldgen)"
    )
    args = ap.parse_args(argv)
    if args.command == "build":
        for case in args.cases or _case_names():
            build(case, args.frontend_root)
    elif args.command == "table":
        table(
            args.detector or ["paper", "default", "fixed_size", "frame_spectral"],
            args.markdown,
            apply_overrides({}, args.settings),
            args.jobs,
        )
    else:
        ablate(
            args.variants, args.markdown, args.jobs, args.detector, [c for c in args.cases.split(",") if c]
        )


if __name__ == "__main__":
    main(sys.argv[1:])
