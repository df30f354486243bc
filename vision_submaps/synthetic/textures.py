"""Procedural textures and decoration artwork for the synthetic indoor worlds.

Every generator returns an 8-bit BGR image (OpenCV channel order) of the requested size in texels, drawn
deterministically from the ``numpy.random.Generator`` it is given. Surfaces (walls, floors, ceilings) are
low-contrast so that they give few stable regions of their own; decorations (framed photographs, posters,
blobs, clocks, windows, bookshelves) are high-contrast and carry most of the regions a detector finds.

Photographs come from the images bundled with scikit-image that load without a network connection.
"""

from __future__ import annotations

import functools
import logging
import string
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError

log = logging.getLogger(__name__)

Image = NDArray[np.uint8]
RGB = tuple[int, int, int]

#: Photographs bundled with scikit-image (no download needed), usable as ``image:`` of a picture.
PHOTOS: tuple[str, ...] = (
    "astronaut",
    "coffee",
    "chelsea",
    "rocket",
    "camera",
    "coins",
    "moon",
    "hubble_deep_field",
    "immunohistochemistry",
    "retina",
    "clock",
    "colorwheel",
    "cell",
    "page",
    "text",
    "brick",
    "gravel",
    "grass",
)


@functools.cache
def photo(name: str) -> Image:
    """A bundled scikit-image photograph as BGR uint8 (H, W, 3).

    Raises:
        ConfigError: when ``name`` is not one of :data:`PHOTOS`.
    """
    if name not in PHOTOS:
        raise ConfigError(f"unknown photo {name!r}; choose one of {', '.join(PHOTOS)}")
    import skimage.data

    img = np.asarray(getattr(skimage.data, name)())
    if img.dtype != np.uint8:
        img = (255 * (img.astype(np.float64) / max(float(img.max()), 1e-9))).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_RGBA2BGR)
    else:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    img.setflags(write=False)
    return img


def bgr(colour: RGB) -> tuple[int, int, int]:
    """OpenCV drawing colour (B, G, R) of an (R, G, B) triple."""
    return (int(colour[2]), int(colour[1]), int(colour[0]))


def _fill(width: int, height: int, colour: RGB) -> Image:
    img = np.empty((height, width, 3), np.uint8)
    img[:] = bgr(colour)
    return img


def smooth_noise(width: int, height: int, cell_px: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """Zero-mean, unit-ish amplitude value noise (H, W) float64 with features about ``cell_px`` texels wide."""
    gw = max(2, int(np.ceil(width / cell_px)) + 2)
    gh = max(2, int(np.ceil(height / cell_px)) + 2)
    grid = rng.standard_normal((gh, gw)).astype(np.float32)
    big = cv2.resize(grid, (int(gw * cell_px), int(gh * cell_px)), interpolation=cv2.INTER_CUBIC)
    return big[:height, :width].astype(np.float64)


def _apply_shading(img: Image, shade: NDArray[np.float64]) -> Image:
    """Add a per-texel brightness offset (H, W) in DN to every channel."""
    out = img.astype(np.float64) + shade[..., None]
    return np.clip(out, 0, 255).astype(np.uint8)


def _vary(colour: RGB, rng: np.random.Generator, amount: float) -> RGB:
    c = np.clip(np.asarray(colour, np.float64) * (1.0 + amount * rng.uniform(-1, 1)), 0, 255)
    return (int(c[0]), int(c[1]), int(c[2]))


# --------------------------------------------------------------------------------------------------- surfaces


def plaster(width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float) -> Image:
    """Painted plaster: flat colour with faint large-scale blotches."""
    shade = 5.0 * smooth_noise(width, height, 0.6 * texels_per_m, rng)
    shade += 1.5 * smooth_noise(width, height, 0.05 * texels_per_m, rng)
    return _apply_shading(_fill(width, height, colour), shade)


def wallpaper(width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float) -> Image:
    """Striped wallpaper: soft vertical stripes 8-15 cm apart, a few DN of contrast."""
    period = rng.uniform(0.08, 0.15) * texels_per_m
    x = np.arange(width, dtype=np.float64)
    stripes = 6.0 * (0.5 + 0.5 * np.sign(np.sin(2 * np.pi * x / period)))
    stripes = cv2.GaussianBlur(stripes[None, :].astype(np.float32), (0, 0), 1.5)[0].astype(np.float64)
    shade = stripes[None, :] - 3.0 + 3.0 * smooth_noise(width, height, 0.5 * texels_per_m, rng)
    return _apply_shading(_fill(width, height, colour), shade)


def brick(width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float) -> Image:
    """Painted brick wall: 24 x 7 cm bricks, thin mortar joints, slight tone changes per brick."""
    img = plaster(width, height, colour, rng, texels_per_m)
    bw, bh = 0.24 * texels_per_m, 0.075 * texels_per_m
    joint = max(1, int(round(0.008 * texels_per_m)))
    shade = np.zeros((height, width), np.float64)
    rows = int(np.ceil(height / bh)) + 1
    cols = int(np.ceil(width / bw)) + 2
    tones = rng.normal(0.0, 4.0, (rows, cols))
    for r in range(rows):
        y0 = int(r * bh)
        off = (bw / 2) * (r % 2)
        for c in range(cols):
            x0 = int(c * bw - off)
            shade[y0 : int(y0 + bh), max(0, x0) : max(0, int(x0 + bw))] = tones[r, c]
        shade[y0 : y0 + joint, :] = -22.0
        for c in range(cols):
            x0 = int(c * bw - off)
            if 0 <= x0 < width:
                shade[y0 : int(y0 + bh), x0 : x0 + joint] = -22.0
    shade = cv2.GaussianBlur(shade.astype(np.float32), (0, 0), 0.8).astype(np.float64)
    return _apply_shading(img, shade)


def concrete(width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float) -> Image:
    """Concrete blocks: 40 x 20 cm blocks with shallow joints and mottled surface."""
    img = plaster(width, height, colour, rng, texels_per_m)
    shade = 4.0 * smooth_noise(width, height, 0.1 * texels_per_m, rng)
    bw, bh = int(0.4 * texels_per_m), int(0.2 * texels_per_m)
    joint = max(1, int(round(0.01 * texels_per_m)))
    for r, y0 in enumerate(range(0, height, bh)):
        shade[y0 : y0 + joint, :] -= 14.0
        for x0 in range(-(bw // 2) * (r % 2), width, bw):
            if x0 >= 0:
                shade[y0 : y0 + bh, x0 : x0 + joint] -= 14.0
    return _apply_shading(img, shade)


def wood_planks(width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float) -> Image:
    """Wooden floor: planks 12-18 cm wide along the texture's y axis, grain, staggered butt joints."""
    img = _fill(width, height, colour)
    shade = np.zeros((height, width), np.float64)
    x = 0
    pw = rng.uniform(0.12, 0.18) * texels_per_m
    while x < width:
        x1 = int(x + pw)
        tone = rng.normal(0.0, 9.0)
        shade[:, x:x1] = tone
        shade[:, x : x + max(1, int(0.006 * texels_per_m))] = -30.0
        y = -rng.uniform(0, 1.5) * texels_per_m
        while y < height:
            y = y + rng.uniform(0.8, 1.6) * texels_per_m
            yi = int(y)
            if 0 <= yi < height:
                shade[yi : yi + max(1, int(0.005 * texels_per_m)), x:x1] = -26.0
        x = x1
    grain = smooth_noise(width, height, 0.02 * texels_per_m, rng)
    grain = cv2.resize(grain.astype(np.float32), (width, height))
    grain = cv2.GaussianBlur(grain, (1, 0), sigmaX=0.1, sigmaY=6.0).astype(np.float64)
    shade += 4.0 * grain
    return _apply_shading(img, shade)


def floor_tiles(width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float) -> Image:
    """Ceramic floor tiles 30-50 cm, dark grout lines, per-tile tone."""
    img = _fill(width, height, colour)
    size = rng.choice([0.3, 0.4, 0.5]) * texels_per_m
    grout = max(1, int(round(0.008 * texels_per_m)))
    shade = 2.0 * smooth_noise(width, height, 0.2 * texels_per_m, rng)
    ny, nx = int(height / size) + 2, int(width / size) + 2
    tones = rng.normal(0, 4.0, (ny, nx))
    for j in range(ny):
        for i in range(nx):
            shade[int(j * size) : int((j + 1) * size), int(i * size) : int((i + 1) * size)] += tones[j, i]
    for j in range(ny):
        shade[int(j * size) : int(j * size) + grout, :] = -35.0
    for i in range(nx):
        shade[:, int(i * size) : int(i * size) + grout] = -35.0
    return _apply_shading(img, shade)


def carpet(width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float) -> Image:
    """Carpet: low-contrast mottled noise with faint large patches."""
    shade = 3.0 * smooth_noise(width, height, 0.04 * texels_per_m, rng)
    shade += 6.0 * smooth_noise(width, height, 0.8 * texels_per_m, rng)
    return _apply_shading(_fill(width, height, colour), shade)


def ceiling_panels(
    width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float
) -> Image:
    """Suspended ceiling: 60 cm panels in a grey grid, some panels are bright lamps."""
    img = _fill(width, height, colour)
    shade = 2.0 * smooth_noise(width, height, 0.3 * texels_per_m, rng)
    p = 0.6 * texels_per_m
    bar = max(1, int(round(0.015 * texels_per_m)))
    ny, nx = int(height / p) + 1, int(width / p) + 1
    for j in range(ny):
        for i in range(nx):
            if (i % 3 == 1) and (j % 3 == 1):
                shade[int(j * p) : int((j + 1) * p), int(i * p) : int((i + 1) * p)] = 60.0
        shade[int(j * p) : int(j * p) + bar, :] = -28.0
    for i in range(nx):
        shade[:, int(i * p) : int(i * p) + bar] = -28.0
    return _apply_shading(img, shade)


def ceiling_plain(
    width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float
) -> Image:
    """Plain painted ceiling with round lamps about every 2 m."""
    img = plaster(width, height, colour, rng, texels_per_m)
    step = 2.0 * texels_per_m
    r = int(0.2 * texels_per_m)
    for y in np.arange(step / 2, height, step):
        for x in np.arange(step / 2, width, step):
            cv2.circle(img, (int(x), int(y)), r + 3, (90, 90, 90), -1, cv2.LINE_AA)
            cv2.circle(img, (int(x), int(y)), r, (252, 252, 252), -1, cv2.LINE_AA)
    return img


#: Surface texture generators by the name used in world files.
SURFACES: dict[str, Callable[[int, int, RGB, np.random.Generator, float], Image]] = {
    "plaster": plaster,
    "wallpaper": wallpaper,
    "brick": brick,
    "concrete": concrete,
    "wood": wood_planks,
    "tiles": floor_tiles,
    "carpet": carpet,
    "panels": ceiling_panels,
    "ceiling": ceiling_plain,
}


def surface(
    name: str, width: int, height: int, colour: RGB, rng: np.random.Generator, texels_per_m: float
) -> Image:
    """Draw the surface texture ``name`` (one of :data:`SURFACES`) of ``width`` x ``height`` texels."""
    if name not in SURFACES:
        raise ConfigError(f"unknown surface texture {name!r}; choose one of {', '.join(SURFACES)}")
    return SURFACES[name](width, height, colour, rng, texels_per_m)


# ------------------------------------------------------------------------------------------------ decorations


def _random_word(rng: np.random.Generator, n: int) -> str:
    return "".join(rng.choice(list(string.ascii_uppercase), n))


def framed_photo(width: int, height: int, name: str, frame: RGB, rng: np.random.Generator) -> Image:
    """A photograph ``name`` centre-cropped to the aspect, inside a passe-partout and a frame."""
    img = _fill(width, height, frame)
    border = max(2, int(0.05 * min(width, height)))
    mat = max(2, int(0.07 * min(width, height)))
    cv2.rectangle(img, (border, border), (width - border - 1, height - border - 1), (236, 240, 242), -1)
    inner_w, inner_h = width - 2 * (border + mat), height - 2 * (border + mat)
    src = photo(name)
    sh, sw = src.shape[:2]
    scale = max(inner_w / sw, inner_h / sh)
    cw, ch = int(inner_w / scale), int(inner_h / scale)
    x0, y0 = (sw - cw) // 2, (sh - ch) // 2
    crop = src[y0 : y0 + ch, x0 : x0 + cw]
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    img[border + mat : border + mat + inner_h, border + mat : border + mat + inner_w] = cv2.resize(
        crop, (inner_w, inner_h), interpolation=interp
    )
    return img


def poster(width: int, height: int, colour: RGB, rng: np.random.Generator) -> Image:
    """A graphic poster: background colour, a few large saturated shapes, a title and lines of text."""
    img = _fill(width, height, colour)
    s = min(width, height)
    palette = [(200, 40, 40), (30, 90, 190), (240, 200, 40), (30, 140, 70), (20, 20, 20), (245, 245, 245)]
    for _ in range(int(rng.integers(2, 5))):
        c = bgr(palette[int(rng.integers(len(palette)))])
        kind = int(rng.integers(3))
        cx, cy = int(rng.uniform(0.2, 0.8) * width), int(rng.uniform(0.3, 0.75) * height)
        r = int(rng.uniform(0.1, 0.25) * s)
        if kind == 0:
            cv2.circle(img, (cx, cy), r, c, -1, cv2.LINE_AA)
        elif kind == 1:
            cv2.rectangle(img, (cx - r, cy - int(0.6 * r)), (cx + r, cy + int(0.6 * r)), c, -1, cv2.LINE_AA)
        else:
            pts = np.array([[cx, cy - r], [cx + r, cy + r], [cx - r, cy + r]], np.int32)
            cv2.fillPoly(img, [pts], c, cv2.LINE_AA)
    ink = (20, 20, 20) if np.mean(colour) > 110 else (240, 240, 240)
    title_scale = 0.9 * width / 300.0
    cv2.putText(
        img,
        _random_word(rng, int(rng.integers(4, 7))),
        (int(0.08 * width), int(0.16 * height)),
        cv2.FONT_HERSHEY_DUPLEX,
        title_scale,
        ink,
        max(1, int(2.2 * title_scale)),
        cv2.LINE_AA,
    )
    y = 0.84 * height
    for _ in range(2):
        cv2.putText(
            img,
            " ".join(_random_word(rng, int(rng.integers(3, 6))) for _ in range(2)),
            (int(0.08 * width), int(y)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45 * title_scale,
            ink,
            max(1, int(1.2 * title_scale)),
            cv2.LINE_AA,
        )
        y += 0.07 * height
    return img


def blob(width: int, height: int, colour: RGB, rng: np.random.Generator) -> tuple[Image, NDArray[np.uint8]]:
    """A distinctive painted ellipse with a contrasting ring; returns (BGR image, alpha mask 0/255)."""
    img = _fill(width, height, colour)
    alpha = np.zeros((height, width), np.uint8)
    centre, axes = (width // 2, height // 2), (width // 2 - 1, height // 2 - 1)
    cv2.ellipse(alpha, centre, axes, 0, 0, 360, 255, -1, cv2.LINE_AA)
    ring = (255, 255, 255) if np.mean(colour) < 128 else (25, 25, 25)
    inner = (max(1, int(0.55 * axes[0])), max(1, int(0.55 * axes[1])))
    cv2.ellipse(img, centre, inner, 0, 0, 360, ring, max(1, int(0.08 * min(width, height))), cv2.LINE_AA)
    return img, alpha


def clock(width: int, height: int, colour: RGB, rng: np.random.Generator) -> tuple[Image, NDArray[np.uint8]]:
    """A round wall clock: rim, white face, hour ticks and two hands; returns (BGR image, alpha mask)."""
    img = _fill(width, height, colour)
    alpha = np.zeros((height, width), np.uint8)
    c = (width // 2, height // 2)
    r = min(width, height) // 2 - 1
    cv2.circle(alpha, c, r, 255, -1, cv2.LINE_AA)
    cv2.circle(img, c, int(0.88 * r), (245, 245, 245), -1, cv2.LINE_AA)
    for k in range(12):
        a = 2 * np.pi * k / 12
        p0 = (int(c[0] + 0.72 * r * np.sin(a)), int(c[1] - 0.72 * r * np.cos(a)))
        p1 = (int(c[0] + 0.84 * r * np.sin(a)), int(c[1] - 0.84 * r * np.cos(a)))
        cv2.line(img, p0, p1, (20, 20, 20), max(1, r // 18), cv2.LINE_AA)
    for length, ang in ((0.5, rng.uniform(0, 2 * np.pi)), (0.75, rng.uniform(0, 2 * np.pi))):
        p = (int(c[0] + length * r * np.sin(ang)), int(c[1] - length * r * np.cos(ang)))
        cv2.line(img, c, p, (20, 20, 20), max(1, r // 14), cv2.LINE_AA)
    return img, alpha


def window(width: int, height: int, frame: RGB, rng: np.random.Generator) -> Image:
    """A window: frame with mullions, bright sky with soft clouds and a dark tree line."""
    img = _fill(width, height, frame)
    t = max(2, int(0.05 * min(width, height)))
    y = np.linspace(0, 1, height)[:, None]
    sky = np.empty((height, width, 3), np.float64)
    sky[..., 0] = 250 - 40 * y
    sky[..., 1] = 225 - 30 * y
    sky[..., 2] = 190 - 20 * y
    clouds = smooth_noise(width, height, 0.2 * width, rng)
    sky += 25 * np.clip(clouds, 0, None)[..., None]
    horizon = (0.7 + 0.08 * smooth_noise(width, 1, 0.1 * width, rng)[0]) * height
    trees = y * height > horizon[None, :]
    sky[trees] = (60, 95, 70)
    img[t:-t, t:-t] = np.clip(sky[t:-t, t:-t], 0, 255).astype(np.uint8)
    cv2.rectangle(img, (width // 2 - t // 2, 0), (width // 2 + t // 2, height), bgr(frame), -1)
    cv2.rectangle(img, (0, height // 2 - t // 2), (width, height // 2 + t // 2), bgr(frame), -1)
    return img


def whiteboard(width: int, height: int, colour: RGB, rng: np.random.Generator) -> Image:
    """A whiteboard in an aluminium frame with handwriting-like marker lines and a diagram."""
    img = _fill(width, height, (170, 172, 175))
    t = max(2, int(0.025 * min(width, height)))
    cv2.rectangle(img, (t, t), (width - t, height - t), (246, 246, 244), -1)
    inks = [(30, 60, 200), (200, 40, 40), (20, 20, 20), (30, 140, 60)]
    scale = width / 500.0
    y = 0.18 * height
    while y < 0.9 * height:
        ink = bgr(inks[int(rng.integers(len(inks)))])
        words = " ".join(_random_word(rng, int(rng.integers(2, 6))).lower() for _ in range(3))
        cv2.putText(
            img,
            words,
            (int(0.06 * width), int(y)),
            cv2.FONT_HERSHEY_SCRIPT_SIMPLEX,
            0.8 * scale,
            ink,
            max(1, int(1.6 * scale)),
            cv2.LINE_AA,
        )
        y += rng.uniform(0.12, 0.2) * height
    cx, cy, r = int(0.78 * width), int(0.5 * height), int(0.15 * min(width, height))
    cv2.circle(img, (cx, cy), r, bgr(inks[0]), max(1, int(2 * scale)), cv2.LINE_AA)
    cv2.rectangle(img, (cx - r, cy + r + 5), (cx + r, cy + 2 * r), bgr(inks[1]), max(1, int(2 * scale)))
    return img


def bookshelf(width: int, height: int, colour: RGB, rng: np.random.Generator) -> Image:
    """Front of a bookcase: wooden carcass, 4-6 shelves holding books of varied colour, height and width."""
    img = _fill(width, height, _vary(colour, rng, 0.1))
    t = max(2, int(0.04 * min(width, height)))
    n_shelves = int(rng.integers(4, 6))
    bay = (height - t) / n_shelves
    dark = (35, 28, 22)
    book_cols = [
        (150, 30, 30),
        (30, 60, 130),
        (200, 170, 60),
        (40, 110, 60),
        (220, 220, 210),
        (90, 40, 90),
        (30, 30, 30),
        (200, 90, 30),
        (120, 150, 170),
    ]
    for s in range(n_shelves):
        y0, y1 = int(t + s * bay), int(t + (s + 1) * bay - t)
        cv2.rectangle(img, (t, y0), (width - t, y1), dark, -1)
        x = t + int(rng.integers(0, 10))
        while x < width - t - 6:
            if rng.random() < 0.12:
                x += int(rng.uniform(0.08, 0.3) * width)
                continue
            bw = int(rng.uniform(0.035, 0.08) * width)
            bh = int(rng.uniform(0.6, 0.92) * (y1 - y0))
            x1 = min(x + bw, width - t)
            c = bgr(_vary(book_cols[int(rng.integers(len(book_cols)))], rng, 0.15))
            cv2.rectangle(img, (x, y1 - bh), (x1 - 1, y1), c, -1)
            x = x1 + 1
    return img


def cabinet(width: int, height: int, colour: RGB, rng: np.random.Generator) -> Image:
    """Front of a cabinet or desk: two doors or a row of drawers with dark gaps and metal handles."""
    img = plaster(width, height, colour, rng, 200.0)
    gap = max(1, int(0.01 * min(width, height)))
    if height > 1.2 * width or rng.random() < 0.5:
        cv2.line(img, (width // 2, 0), (width // 2, height), (30, 30, 30), gap, cv2.LINE_AA)
        for x in (width // 2 - int(0.06 * width), width // 2 + int(0.06 * width)):
            cv2.rectangle(
                img, (x - gap, int(0.4 * height)), (x + gap, int(0.6 * height)), (200, 200, 205), -1
            )
    else:
        n = int(rng.integers(2, 5))
        for k in range(1, n):
            y = int(k * height / n)
            cv2.line(img, (0, y), (width, y), (30, 30, 30), gap, cv2.LINE_AA)
        for k in range(n):
            y = int((k + 0.5) * height / n)
            cv2.rectangle(img, (int(0.4 * width), y - gap), (int(0.6 * width), y + gap), (200, 200, 205), -1)
    cv2.rectangle(img, (0, 0), (width - 1, height - 1), (40, 40, 40), gap)
    return img


def wall_plate(img: NDArray[np.uint8], x: int, y: int, size: int, kind: str) -> None:
    """Draw (in place) a light switch or a power socket plate of ``size`` texels centred at (x, y)."""
    h = size // 2
    cv2.rectangle(img, (x - h + 1, y - h + 2), (x + h + 1, y + h + 2), (90, 90, 90), -1, cv2.LINE_AA)
    cv2.rectangle(img, (x - h, y - h), (x + h, y + h), (238, 238, 235), -1, cv2.LINE_AA)
    if kind == "switch":
        cv2.rectangle(
            img, (x - h // 3, y - h // 2), (x + h // 3, y + h // 2), (170, 170, 168), -1, cv2.LINE_AA
        )
    else:
        cv2.circle(img, (x, y), max(2, int(0.6 * h)), (200, 200, 198), -1, cv2.LINE_AA)
        for dx in (-h // 4, h // 4):
            cv2.circle(img, (x + dx, y), max(1, h // 10), (40, 40, 40), -1, cv2.LINE_AA)


def door_frame(img: Image, x0: int, x1: int, y_top: int, thickness: int, colour: RGB) -> None:
    """Draw a door casing (in place) around the opening [x0, x1) x [y_top, bottom) of a wall texture."""
    h = img.shape[0]
    c = bgr(colour)
    cv2.rectangle(img, (x0 - thickness, y_top - thickness), (x1 + thickness, h), c, -1)
