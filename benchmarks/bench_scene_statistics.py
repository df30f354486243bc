"""What sets the region detector's operating point per scene: contrast, noise, and the number of structures.

For each source (a sequence folder in the project's or EuRoC's layout, or a folder of images), on up to
``--images`` left images spread over it, prints the medians of

* the image noise (Immerkær's estimate, grey levels) and the 1st-99th percentile spread of the grey levels,
* the stretch gain of the contrast normalisation (:mod:`vision_submaps.frontend.photometric`),
* the left regions kept at the default detection settings and at the sparse-scene settings
  (``StereoConfig.sparse_regions``), both on the normalised image,
* the fraction of images below ``StereoConfig.sparse_below`` regions at the default settings (the images after
  which the front end switches to the sparse-scene settings).

It shows which image statistic the sparse-scene switch follows: a rule on contrast or noise could only replace
it if the sources that need the finer settings differed from the others in contrast or noise.

Usage::

    python benchmarks/bench_scene_statistics.py [SOURCE ...] [--images 12] [--data DIR]

Without sources: EuRoC V1_01 micro, the Middlebury and Oxford images of the shared data, and every rendered
sequence in the world caches (``~/.cache/vision_submaps/worlds`` and ``.../worldgen``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

import cv2
import numpy as np

from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.photometric import noise_sigma, normalise_contrast, percentile_spread
from vision_submaps.frontend.regions import detect_regions

DEFAULT_DATA = Path(
    os.environ.get("VISION_SUBMAPS_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
CACHE = Path(os.environ.get("VISION_SUBMAPS_CACHE", Path.home() / ".cache" / "vision_submaps"))


def left_images(source: Path) -> list[Path]:
    """The left images of a sequence folder (project layout ``left/``, EuRoC ``mav0/cam0/data/``) or the
    images of a plain folder (Middlebury's ``im2.png`` / ``*_left.png``, Oxford's ``img1.png`` only)."""
    for sub in ("left", "mav0/cam0/data"):
        if (source / sub).is_dir():
            return sorted((source / sub).glob("*.png"))
    for pattern in ("im2.png", "*_left.png", "img1.png"):
        found = sorted(source.glob(pattern))
        if found:
            return found
    return sorted(p for p in source.iterdir() if p.suffix.lower() in (".png", ".jpg", ".ppm", ".pgm"))


def default_sources(data: Path) -> list[tuple[str, list[Path]]]:
    """EuRoC micro, Middlebury and Oxford (each scene's first image), and the cached renders."""
    out: list[tuple[str, list[Path]]] = []
    euroc = data / "sequences" / "euroc_v101_micro"
    if euroc.is_dir():
        out.append(("EuRoC V1_01 micro", left_images(euroc)))
    pairs = data / "stereo_pairs"
    if pairs.is_dir():
        out.append(
            ("Middlebury", [p for d in sorted(pairs.iterdir()) if d.is_dir() for p in left_images(d)[:1]])
        )
    oxford = data / "region_benchmarks_oxford_affine"
    if oxford.is_dir():
        out.append(
            (
                "Oxford affine",
                [d / "img1.png" for d in sorted(oxford.iterdir()) if (d / "img1.png").is_file()],
            )
        )
    for cache in (CACHE / "worldgen", CACHE / "worlds"):
        if cache.is_dir():
            for d in sorted(cache.iterdir()):
                if d.is_dir() and left_images(d):
                    out.append((f"{cache.name}/{d.name}", left_images(d)))
    return out


def measure(images: list[Path], n: int, cfg: StereoConfig) -> dict[str, float]:
    """Median statistics over up to ``n`` images spread over the list."""
    picked = [images[i] for i in np.unique(np.linspace(0, len(images) - 1, min(n, len(images))).astype(int))]
    rows = []
    for path in picked:
        grey = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if grey is None:
            raise SystemExit(f"{path}: not a readable image")
        spread, _ = percentile_spread(grey)
        norm, gain = normalise_contrast(grey, cfg.contrast)
        n_default = len(detect_regions(norm, cfg.regions))
        n_sparse = len(detect_regions(norm, cfg.sparse_regions))
        rows.append((noise_sigma(grey), spread, gain, n_default, n_sparse))
    cols = list(zip(*rows, strict=True))
    return {
        "images": float(len(rows)),
        "noise": statistics.median(cols[0]),
        "spread": statistics.median(cols[1]),
        "gain": statistics.median(cols[2]),
        "default": statistics.median(cols[3]),
        "sparse": statistics.median(cols[4]),
        "below": float(np.mean(np.asarray(cols[3]) < cfg.sparse_below)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sources", nargs="*", type=Path, help="sequence or image folders")
    ap.add_argument("--images", type=int, default=12, help="images per source (spread over it)")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = ap.parse_args(argv)
    if args.sources:
        missing = [s for s in args.sources if not s.is_dir()]
        if missing:
            raise SystemExit(f"not a folder: {missing[0]}")
        sources = [(str(s), left_images(s)) for s in args.sources]
    else:
        sources = default_sources(args.data)
    sources = [(name, imgs) for name, imgs in sources if imgs]
    if not sources:
        raise SystemExit(f"no images found (data folder {args.data}, caches under {CACHE})")
    cfg = StereoConfig()
    cv2.setNumThreads(1)
    print(
        "| source | images | noise σ | spread (1-99 %) | gain | regions, default | regions, sparse settings "
        f"| images < {cfg.sparse_below} regions |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, imgs in sources:
        m = measure(imgs, args.images, cfg)
        print(
            f"| {name} | {m['images']:.0f} | {m['noise']:.2f} | {m['spread']:.0f} | {m['gain']:.2f} "
            f"| {m['default']:.0f} | {m['sparse']:.0f} | {100 * m['below']:.0f} % |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
