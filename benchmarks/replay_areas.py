"""Replay area detectors over cached front-end + mapper outputs of the rendered cases (and EuRoC V1_01 micro).

The expensive part of a run (regions, descriptors, stereo, EKF) does not depend on the area detector until the
first split. ``build`` runs it once per case with no area detection and saves, per frame, what the detector
sees (matched ids, the map's ids and world positions, the camera pose, removed ids) plus every landmark's
descriptor, to ``<cache>/<case>.npz``. ``table`` replays any detector over those files in seconds and scores it
with :func:`vision_submaps.evaluation.transitions.match_transitions` (tolerance 1 m of true travel).

Replay approximation: after a replayed split the landmarks closed with the old local map are no longer
matched (as in the pipeline, where the mapper drops them); the pipeline would instead create new landmarks
for re-observed old-area surfaces, which the cache cannot provide. Revisits go through
:class:`vision_submaps.areas.topology.TopologicalMap` with the cached descriptors, as in ``pipeline.py``.

Usage:
    python benchmarks/replay_areas.py build [CASE ...]           # CASE: world/trajectory or "euroc"
    python benchmarks/replay_areas.py widths [CASE ...]          # recompute the free widths only
    python benchmarks/replay_areas.py table [--detector NAME ...] [--set KEY=VALUE ...] [--markdown]

The cache folder is ``$VISION_SUBMAPS_REPLAY`` (default ``/tmp/vision_submaps_replay``).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from vision_submaps.areas.baselines import make_baseline
from vision_submaps.areas.config import AreaConfig, BaselineConfig, TopologyConfig
from vision_submaps.areas.inputs import AreaInput
from vision_submaps.areas.registry import make_area_detector
from vision_submaps.areas.topology import TopologicalMap
from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.evaluation import EvaluationConfig, match_transitions, read_truth

sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate_worlds import SCENARIOS, default_worlds_dir, worldgen_case  # noqa: E402

CACHE = Path(os.environ.get("VISION_SUBMAPS_REPLAY", "/tmp/vision_submaps_replay"))
#: The real static sequence (shared data folder, as the tests find it: $VISION_SUBMAPS_DATA or ../shared/data).
EUROC = (
    Path(os.environ.get("VISION_SUBMAPS_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    / "sequences"
    / "euroc_v101_micro"
)


def _case_names() -> list[str]:
    """The project's cases, EuRoC V1_01 micro and worldgen's V1–V6 (``validate_worlds.py`` renders those)."""
    from vision_submaps.synthetic.generate import list_cases

    return [f"{c.world}/{c.trajectory}" for c in list_cases()] + ["euroc", *SCENARIOS]


def _renderer(case: str) -> str:
    return "worldgen" if case in SCENARIOS else "real" if case == "euroc" else "project"


def _sequence_path(case: str) -> Path:
    if case == "euroc":
        return EUROC
    if case in SCENARIOS:
        return worldgen_case(case, default_worlds_dir(), jobs=2).path
    from vision_submaps.synthetic.generate import cached_sequence

    world, traj = case.split("/")
    return Path(cached_sequence(world, traj))


def _cache_file(case: str) -> Path:
    return CACHE / (case.replace("/", "-") + ".npz")


def build(case: str) -> Path:
    """Run front end + mapper (no area detection) over one case and save the detector's inputs (and the free
    widths along the mapper's poses, as the pipeline computes them)."""
    from vision_submaps.areas.freespace import FreeSpace
    from vision_submaps.core.geometry import transform_points
    from vision_submaps.datasets.sequence import open_sequence
    from vision_submaps.run.pipeline import Pipeline, PipelineConfig, RunConfig

    seq_path = _sequence_path(case)
    seq = open_sequence(seq_path)
    pipe = Pipeline(seq.rectified_rig, PipelineConfig(run=RunConfig(checkpoint_every=0)))
    matched, map_ids, map_pts, removed, stamps, poses = [], [], [], [], [], []
    free: list[float] = []
    fs = FreeSpace(pipe.cfg.areas.freespace)
    desc: dict[int, np.ndarray] = {}
    t0 = time.perf_counter()
    try:
        for fr in seq:
            fe = pipe.front_end(fr.left, fr.right, fr.index)
            mf = pipe.mapper.process(fr.index, fr.timestamp_s, fe.landmarks)
            free.append(fs.update(fe.scan, mf.T_world_cam, mf.T_world_cam[:3, 1]))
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
            if fr.index % 100 == 0:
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
        T_world_cam=np.array(poses),
        timestamps=np.array(stamps),
        desc_ids=did,
        desc=np.array([desc[i] for i in did.tolist()], dtype=np.float32).reshape(len(did), -1),
    )
    np.save(CACHE / (case.replace("/", "-") + "-widths.npy"), np.array(free, dtype=np.float64))
    print(f"{case}: {len(poses)} frames in {time.perf_counter() - t0:.0f} s -> {out}", flush=True)
    return out


def widths(case: str) -> Path:
    """Free widths at the camera per frame (:mod:`vision_submaps.areas.freespace`), from the images and cached poses."""
    from vision_submaps.areas.freespace import FreeSpace
    from vision_submaps.datasets.sequence import open_sequence
    from vision_submaps.frontend.rangescan import RangeScanner
    from vision_submaps.run.pipeline import PipelineConfig

    z = np.load(_cache_file(case))
    poses = z["T_world_cam"]
    seq = open_sequence(Path(str(z["sequence"])))
    defaults = PipelineConfig()
    cfg = defaults.frontend.rangescan
    fs = FreeSpace(defaults.areas.freespace)
    scanner = RangeScanner(seq.rectified_rig, cfg)
    w = np.full(poses.shape[0], np.nan)
    t0 = time.perf_counter()
    for fr in seq:
        if fr.index >= poses.shape[0]:
            break
        scan = scanner.scan(fr.left, fr.right) if fr.index % cfg.every_frames == 0 else None
        w[fr.index] = fs.update(scan, poses[fr.index], poses[fr.index][:3, 1])
    out = CACHE / (case.replace("/", "-") + "-widths.npy")
    np.save(out, w)
    print(f"{case}: free widths of {w.size} frames in {time.perf_counter() - t0:.0f} s -> {out}", flush=True)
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
        wpath = path.with_name(path.stem + "-widths.npy")
        self.width = np.load(wpath) if wpath.is_file() else np.full(self.n_frames, np.nan)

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

    def descriptors(self, ids: np.ndarray) -> np.ndarray:
        pos = np.clip(np.searchsorted(self.desc_ids, ids), 0, max(len(self.desc_ids) - 1, 0))
        return self.desc[pos]


def replay(rep: Replay, detector: str, area_cfg: AreaConfig | None = None) -> dict[str, Any]:
    """Run one detector over a cached case, with the pipeline's transition/revisit logic; split frames etc."""
    cfg = area_cfg or AreaConfig()
    if detector in ("fixed_size", "frame_spectral"):
        det: Any = make_baseline(detector, cfg, BaselineConfig())
    else:
        from dataclasses import replace

        det = make_area_detector(replace(cfg, detector=detector))
    topo = TopologicalMap(TopologyConfig())
    closed: set[int] = set()  # landmarks that left with a closed local map
    events: list[tuple[int, str]] = []
    entered: dict[int, int] = {}  # decision frame -> estimated frame of entry into the new area
    t_total = 0.0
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
                free_width_m=float(rep.width[f]),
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
    truth = read_truth(rep.sequence) if (rep.sequence / "groundtruth").is_dir() else None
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


def table(detectors: list[str], markdown: bool, overrides: dict[str, Any] | None = None) -> None:
    rows = []
    all_err: dict[str, list[float]] = {d: [] for d in detectors}
    counts: dict[str, list[int]] = {d: [0, 0, 0] for d in detectors}  # matched, detected, true
    for case in _case_names():
        path = _cache_file(case)
        if not path.is_file():
            print(f"(no cache for {case}; run build)", file=sys.stderr)
            continue
        rep = Replay(path)
        for name in detectors:
            r = replay(rep, name, from_dict(AreaConfig, overrides or {}))
            s = score(rep, r["events"])
            errs = [p["error_m"] for p in s["per"] if p.get("detected_frame") is not None]
            all_err[name].extend(abs(e) for e in errs)
            counts[name][0] += len(errs)
            counts[name][1] += len(r["events"])
            counts[name][2] += len(s["true"])
            err_txt = ", ".join(f"{e:+.2f}" for e in errs) or "-"
            missed = len(s["true"]) - len(errs)
            if missed:
                err_txt += f" ({missed} missed)"
            ev_txt = ", ".join(f"{f}{'r' if k.startswith('reenter') else ''}" for f, k in r["events"])
            rows.append((case, name, s["true"], ev_txt, err_txt, len(s["false"]), r["ms_per_frame"]))
    if markdown:
        print(
            "| case | detector | true transitions | split frames (r: re-entry) | error (m) | false splits | ms/frame |"
        )
        print("|---|---|---|---|---|---|---|")
        for c, n, t, e, err, fs, ms in rows:
            print(f"| {c} | {n} | {t} | [{e}] | {err} | {fs} | {ms:.1f} |")
    else:
        for c, n, t, e, err, fs, ms in rows:
            print(f"{c:32s} {n:15s} true {t!s:16s} splits [{e}] err {err} false {fs} ({ms:.1f} ms/frame)")
    print()
    for name in detectors:
        mt, nd, nt = counts[name]
        p = mt / nd if nd else 1.0
        rec = mt / nt if nt else 1.0
        f1 = 2 * p * rec / (p + rec) if p + rec > 0 else 0.0
        med = float(np.median(all_err[name])) if all_err[name] else float("nan")
        print(
            f"{name:15s} overall: matched {mt}/{nt} true, {nd} detected, F1 {f1:.3f}, median |err| {med:.2f} m"
        )


def main(argv: list[str]) -> None:
    if not argv or argv[0] not in ("build", "widths", "table"):
        print(__doc__)
        raise SystemExit(2)
    if argv[0] == "build":
        for case in argv[1:] or _case_names():
            build(case)
        return
    if argv[0] == "widths":
        for case in argv[1:] or _case_names():
            widths(case)
        return
    detectors: list[str] = []
    markdown = False
    settings: list[str] = []
    it = iter(argv[1:])
    for a in it:
        if a == "--detector":
            detectors.append(next(it))
        elif a == "--set":
            settings.append(
                next(it)
            )  # an AreaConfig key, e.g. crossing_evidence=boundary, experimental.max_depth=2
        elif a == "--markdown":
            markdown = True
    table(
        detectors or ["paper", "default", "fixed_size", "frame_spectral"],
        markdown,
        apply_overrides({}, settings),
    )


if __name__ == "__main__":
    main(sys.argv[1:])
