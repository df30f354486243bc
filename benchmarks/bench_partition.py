"""Timing of the spectral partition and per-frame cost of area detection; area-detection table.

Usage:
    python benchmarks/bench_partition.py timing      # ms per partition at 300 / 2000 landmarks, 10,000-frame stream,
                                                     # view-region test over a full camera track
    python benchmarks/bench_partition.py table       # case x detector: split frames, error (m), false splits
"""

from __future__ import annotations

import sys
import time

import numpy as np

from vision_submaps.areas.config import MAX_TRACK_FRAMES, AreaConfig
from vision_submaps.areas.covisibility import CovisibilityGraph
from vision_submaps.areas.evidence import mostly_in
from vision_submaps.areas.inputs import AreaInput
from vision_submaps.areas.registry import make_area_detector
from vision_submaps.areas.spectral import SpectralConfig, bisect
from vision_submaps.synthetic.streams import make_stream


def _band_graph(n: int, visible: int, seed: int) -> CovisibilityGraph:
    rng = np.random.default_rng(seed)
    ids = rng.choice(1 << 40, n, replace=False).astype(np.int64)
    g = CovisibilityGraph()
    for f in range(2 * n):
        c = f // 2
        sel = ids[max(0, c - visible // 2) : min(n, c + visible // 2)]
        g.add_frame(f, sel[rng.random(sel.size) > 0.1])
    return g


def timing() -> None:
    for n in (300, 2000):
        g = _band_graph(n, 80, 0)
        sim = g.similarity()
        t_sim = []
        for _ in range(10):
            t0 = time.perf_counter()
            sim = g.similarity()
            t_sim.append(time.perf_counter() - t0)
        for name, cfg in (
            ("default", SpectralConfig()),
            ("shift_invert", SpectralConfig(sparse_method="shift_invert")),
        ):
            prev = bisect(sim.W, cfg, check=False)
            times = []
            for _ in range(10):
                t0 = time.perf_counter()
                bisect(sim.W, cfg, v0=prev.fiedler, check=False)
                times.append(time.perf_counter() - t0)
            print(
                f"{n:5d} landmarks ({sim.W.nnz} nnz): similarity {1e3 * np.median(t_sim):6.2f} ms, "
                f"bisect[{name}, {prev.method}] median {1e3 * np.median(times):6.2f} ms, min {1e3 * min(times):6.2f} ms"
            )
    s = make_stream("long", seed=0, n_frames=10_000)
    det = make_area_detector(AreaConfig())
    per_frame = np.zeros(len(s))
    nodes = np.zeros(len(s), dtype=int)
    for f in range(len(s)):
        t0 = time.perf_counter()
        d = det.update(AreaInput(**s.frame_inputs(f)))
        per_frame[f] = time.perf_counter() - t0
        nodes[f] = d.n_nodes
    print(
        f"10,000-frame stream, default detector: first 1000 frames {1e3 * per_frame[:1000].mean():.2f} ms/frame "
        f"(graph {nodes[:1000].mean():.0f} nodes), last 1000 {1e3 * per_frame[-1000:].mean():.2f} ms/frame "
        f"(graph {nodes[-1000:].mean():.0f} nodes), max graph {nodes.max()}"
    )

    # The view-region test looks at every frame of the camera track kept since the map started; after a long
    # stay in one area that is up to MAX_TRACK_FRAMES frames.
    rng = np.random.default_rng(0)
    n_track = MAX_TRACK_FRAMES
    track = [rng.choice(5000, 50, replace=False).astype(np.int64) for _ in range(n_track)]
    closed = rng.choice(5000, 150, replace=False).astype(np.int64)
    times = []
    for _ in range(10):
        t0 = time.perf_counter()
        mostly_in(track, closed)
        times.append(time.perf_counter() - t0)
    print(
        f"view-region test over a {n_track}-frame track (50 matches per frame): median {1e3 * np.median(times):.1f} ms"
    )


CASES = ("room_corridor", "room_corridor_room", "room_corridor_room_alt", "loop", "single_room", "static")


def table() -> None:
    print("| case | detector | true transitions | split frames | error (m travelled) | false splits |")
    print("|---|---|---|---|---|---|")
    for case in CASES:
        s = make_stream(case, seed=0)
        truth = [t[0] for t in s.transitions]
        for name in ("paper", "default"):
            det = make_area_detector(AreaConfig(detector=name))
            splits = [f for f in range(len(s)) if det.update(AreaInput(**s.frame_inputs(f))).split]
            # A split is true if it is the first split within [-2 m, +3 m] of travel of a not yet matched transition.
            errors, false, used = [], 0, set()
            for f in splits:
                best = None
                for k, t in enumerate(truth):
                    e = s.travelled_m[f] - s.travelled_m[t]
                    if k not in used and -2.0 <= e <= 3.0 and (best is None or abs(e) < abs(best[1])):
                        best = (k, e)
                if best is None:
                    false += 1
                else:
                    used.add(best[0])
                    errors.append(f"{best[1]:+.2f}")
            missed = len(truth) - len(used)
            print(
                f"| {case} | {name} | {truth} | {splits} | {', '.join(errors) or '-'}"
                f"{f' ({missed} missed)' if missed else ''} | {false} |"
            )


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else "timing"
    modes = {"timing": timing, "table": table}
    if mode not in modes:
        sys.exit(__doc__)  # the usage, e.g. for --help
    modes[mode]()
