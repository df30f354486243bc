"""Render speed of the synthetic worlds: seconds for an N-frame stereo sequence (default 600 frames, 640x480).

    python benchmarks/bench_render.py [--world two_rooms] [--trajectory return] [--frames 600]

Prints wall time, CPU time of this process and its workers, and ms per stereo pair.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from vision_submaps.synthetic.generate import render_sequence


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--world", default="two_rooms")
    ap.add_argument("--trajectory", default="return")
    ap.add_argument("--frames", type=int, default=600)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        c0 = time.process_time()
        out = render_sequence(args.world, args.trajectory, Path(tmp) / "seq", frames=args.frames)
        wall = time.perf_counter() - t0
        cpu_self = time.process_time() - c0
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = cpu_self + children.ru_utime + children.ru_stime
        n = len(list((out / "left").glob("*.png")))
    print(
        f"{args.world}/{args.trajectory}: {n} stereo pairs rendered in {wall:.1f} s wall ({1e3 * wall / n:.0f} ms/pair), "
        f"{cpu:.1f} s CPU ({1e3 * cpu / n:.0f} ms/pair)"
    )


if __name__ == "__main__":
    main()
