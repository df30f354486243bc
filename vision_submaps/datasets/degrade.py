"""Degraded copies of a recorded sequence, to check the front end on low-contrast imagery.

:func:`low_contrast_copy` copies an EuRoC/ASL folder with every camera image's contrast reduced about mid-grey
and Gaussian noise added, ``I' = 128 + (I - 128) / factor + N(0, sigma²)`` (rounded, clipped to 8 bits): the
look of a white-walled room, a dim exposure or a low-dynamic-range sensor. Calibration, timestamps and ground
truth are copied unchanged, so a run on the copy is scored against the same truth.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np

from vision_submaps.core.errors import InputError, OutputError
from vision_submaps.core.formats import StagedFolder


def reduce_contrast(
    image: np.ndarray, factor: float, noise_sigma: float, rng: np.random.Generator
) -> np.ndarray:
    """``128 + (image - 128) / factor`` plus N(0, noise_sigma²) noise, as uint8."""
    out = 128.0 + (image.astype(np.float64) - 128.0) / factor
    if noise_sigma > 0.0:
        out += rng.normal(0.0, noise_sigma, image.shape)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def low_contrast_copy(
    source: str | Path,
    out_dir: str | Path,
    factor: float = 4.0,
    noise_sigma: float = 1.5,
    seed: int = 0,
    overwrite: bool = False,
) -> Path:
    """Copy an EuRoC/ASL sequence folder with every image of ``mav0/cam*/data`` at ``1/factor`` contrast plus
    noise (module docstring); one noise draw per image, from ``seed`` and the image's place in the folder.

    Raises:
        InputError: ``source`` has no ``mav0/cam0/data`` folder, or an image cannot be read.
        OutputError: ``out_dir`` exists (without ``overwrite``) or cannot be written.
    """
    src = Path(source)
    if not (src / "mav0" / "cam0" / "data").is_dir():
        raise InputError(src, "not an EuRoC/ASL sequence (no mav0/cam0/data folder)")
    if not factor >= 1.0 or not noise_sigma >= 0.0:
        raise InputError(src, f"factor must be >= 1 and noise_sigma >= 0, got {factor} and {noise_sigma}")
    out = Path(out_dir)
    try:
        with StagedFolder(out, overwrite) as stage:
            shutil.copytree(src, stage.path, dirs_exist_ok=True, ignore=shutil.ignore_patterns("*.png"))
            for cam_index, cam in enumerate(sorted(p for p in (src / "mav0").glob("cam*") if p.is_dir())):
                for k, png in enumerate(sorted((cam / "data").glob("*.png"))):
                    image = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
                    if image is None:
                        raise InputError(png, "cannot be read as an image")
                    rng = np.random.default_rng([seed, cam_index, k])
                    dst = stage.path / png.relative_to(src)
                    if not cv2.imwrite(str(dst), reduce_contrast(image, factor, noise_sigma, rng)):
                        raise OutputError(dst, "cannot be written")
    except OSError as exc:
        raise OutputError(out, f"cannot write the low-contrast copy ({exc})") from exc
    return out
