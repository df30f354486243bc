"""The image pairs of a calibration folder: which files pair up, and reading them as grey images.

Three layouts are accepted (``left/`` + ``right/`` subfolders, ``left01.jpg``/``right01.jpg``,
``01_left.png``/``01_right.png``, see ``docs/calibration.md``); images without a partner and images of
different sizes are errors that name the files.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import InputError
from vision_submaps.core.formats import IMAGE_SUFFIXES, list_images


@dataclass(frozen=True)
class ImagePair:
    """One left/right calibration pair.

    Attributes:
        name: the view's name in reports (the common part of the two file names, e.g. ``01``).
        left: left image file.
        right: right image file.
    """

    name: str
    left: Path
    right: Path


_SIDE_PATTERNS = (
    # left01.jpg / right01.jpg, Left_3.png, ...
    re.compile(r"^(?P<side>left|right)(?P<key>.*)$", re.IGNORECASE),
    # 01_left.jpg / 01-right.png / img01left.png
    re.compile(r"^(?P<key>.*?)[_\-.]?(?P<side>left|right)$", re.IGNORECASE),
)


def _natural_key(name: str) -> tuple[Any, ...]:
    return tuple(int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name))


def find_image_pairs(folder: str | Path) -> list[ImagePair]:
    """Pair the left and right images of a calibration folder.

    Accepted layouts (checked in this order):
        * subfolders ``left/`` and ``right/`` holding images with equal file stems (``left/01.png``,
          ``right/01.png``);
        * ``left<key>.<ext>`` / ``right<key>.<ext>`` in the folder (OpenCV's sample: ``left01.jpg``);
        * ``<key>_left.<ext>`` / ``<key>_right.<ext>`` (also ``-``, ``.`` or nothing before the side).

    Matching of ``left``/``right`` is case-insensitive. Pairs are sorted naturally by key.

    Raises:
        InputError: the folder is missing, holds no images, the images follow none of the layouts, or some
            images have no partner (the message lists them).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "calibration image folder not found")
    lefts: dict[str, Path] = {}
    rights: dict[str, Path] = {}
    sub_l, sub_r = folder / "left", folder / "right"
    if sub_l.is_dir() and sub_r.is_dir():
        lefts = {p.stem: p for p in list_images(sub_l)}
        rights = {p.stem: p for p in list_images(sub_r)}
        if not lefts and not rights:
            raise InputError(folder, "the left/ and right/ subfolders hold no images")
    else:
        images = list_images(folder)
        if not images:
            raise InputError(
                folder, f"no images ({', '.join(IMAGE_SUFFIXES)}) and no left/ + right/ subfolders"
            )
        unmatched: list[str] = []
        for p in images:
            for pat in _SIDE_PATTERNS:
                m = pat.match(p.stem)
                if m:
                    key = m.group("key").strip("_-.") or "0"
                    (lefts if m.group("side").lower() == "left" else rights)[key] = p
                    break
            else:
                unmatched.append(p.name)
        if not lefts and not rights:
            raise InputError(
                folder,
                "no image names say left or right (expected left01.jpg/right01.jpg, 01_left.png/01_right.png "
                f"or left/ and right/ subfolders); found e.g. {', '.join(unmatched[:5])}",
            )
    only_l = sorted(set(lefts) - set(rights), key=_natural_key)
    only_r = sorted(set(rights) - set(lefts), key=_natural_key)
    if only_l or only_r:
        parts = []
        if only_l:
            parts.append("left images without a right partner: " + ", ".join(lefts[k].name for k in only_l))
        if only_r:
            parts.append("right images without a left partner: " + ", ".join(rights[k].name for k in only_r))
        raise InputError(
            folder, f"{len(lefts)} left and {len(rights)} right images do not pair up; " + "; ".join(parts)
        )
    return [ImagePair(k, lefts[k], rights[k]) for k in sorted(lefts, key=_natural_key)]


def _read_gray(path: Path) -> NDArray[np.uint8]:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError(path, "cannot read the image")
    return np.asarray(img, dtype=np.uint8)


def load_pairs(
    pairs: Sequence[ImagePair],
) -> tuple[list[tuple[NDArray[np.uint8], NDArray[np.uint8]]], tuple[int, int]]:
    """Read the pairs as grey images and check that every image has the same size.

    Returns:
        The (left, right) images in the order of ``pairs`` and the common (width, height).

    Raises:
        InputError: an image cannot be read, or images differ in size (the message names them).
    """
    if not pairs:
        raise InputError(Path("."), "no image pairs given")
    images = []
    sizes: dict[tuple[int, int], list[str]] = {}
    for pair in pairs:
        left, right = _read_gray(pair.left), _read_gray(pair.right)
        images.append((left, right))
        for path, img in ((pair.left, left), (pair.right, right)):
            sizes.setdefault((img.shape[1], img.shape[0]), []).append(path.name)
    if len(sizes) > 1:
        common = max(sizes, key=lambda s: len(sizes[s]))
        odd = "; ".join(f"{w}x{h}: {', '.join(names)}" for (w, h), names in sizes.items() if (w, h) != common)
        raise InputError(
            pairs[0].left.parent,
            f"images have different sizes (most are {common[0]}x{common[1]}; {odd}); all must match",
        )
    return images, next(iter(sizes))
