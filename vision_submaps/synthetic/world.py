"""World model of the synthetic indoor scenes: areas, doors, decorations and trajectories, loaded from YAML.

A world is a set of named *areas* (axis-aligned boxes on the floor plan, each with its own wall, floor and
ceiling appearance), *doors* (openings in the wall two touching areas share), *decorations* (pictures,
posters, blobs, clocks, windows, whiteboards on walls; shelves, cabinets, desks standing against walls) and
named *trajectories* (floor-plan waypoints walked at a constant speed). The world frame has z up and the
floor at z = 0; x and y are floor-plan coordinates in metres.

The file format is documented in ``docs/synthetic_worlds.md``; the worlds shipped with the project live in
``sequences/worlds/``. Loading validates everything and raises :class:`~vision_submaps.core.errors.InputError`
naming the file and the offending key.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from vision_submaps.core.errors import ConfigError, InputError

from . import textures

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
RGB = tuple[int, int, int]

#: Sides of an area box, named for the direction their outward normal points to (north = +y, east = +x).
SIDES: tuple[str, ...] = ("south", "east", "north", "west")
WALL_KINDS: tuple[str, ...] = ("picture", "poster", "blob", "clock", "window", "whiteboard")
FURNITURE_KINDS: tuple[str, ...] = ("shelf", "cabinet", "desk")
_EPS = 1e-6


def worlds_dir() -> Path:
    """Folder of the world files shipped with the project (``sequences/worlds``); ``VISION_SUBMAPS_WORLDS``
    overrides it."""
    env = os.environ.get("VISION_SUBMAPS_WORLDS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "sequences" / "worlds"


# ------------------------------------------------------------------------------------------------ data model


@dataclass(frozen=True)
class SurfaceStyle:
    """Appearance of one kind of surface of an area."""

    texture: str  # generator name from textures.SURFACES (plaster, brick, wood, tiles, panels, ...)
    colour: RGB  # base colour (R, G, B), 0-255


@dataclass(frozen=True)
class Scatter:
    """How many wall decorations of each kind are placed at random (seeded) on an area's free wall space."""

    pictures: int = 0  # framed photographs
    posters: int = 0  # graphic posters with text
    blobs: int = 0  # painted ellipses
    clocks: int = 0  # round wall clocks


@dataclass(frozen=True)
class Area:
    """A named room or corridor: an axis-aligned box on the floor plan."""

    name: str  # unique name, used in ground truth (areas.csv, transitions.csv)
    box_m: tuple[float, float, float, float]  # (x_min, y_min, x_max, y_max) on the floor plan, metres
    height_m: float  # floor-to-ceiling height, metres
    wall: SurfaceStyle  # appearance of the four walls
    floor: SurfaceStyle  # appearance of the floor
    ceiling: SurfaceStyle  # appearance of the ceiling
    exposure: float  # gain (1 = neutral) of the camera's auto-exposure while it is in this area
    scatter: Scatter  # randomly placed extra wall decorations

    def contains(self, x: float, y: float) -> bool:
        """True when the floor-plan point (x, y) in metres lies in the box (boundary included)."""
        x0, y0, x1, y1 = self.box_m
        return x0 - _EPS <= x <= x1 + _EPS and y0 - _EPS <= y <= y1 + _EPS


@dataclass(frozen=True)
class Door:
    """An opening in the wall shared by two touching areas."""

    areas: tuple[str, str]  # names of the two areas it connects
    side: str  # side of areas[0] the door is in (the opposite side of areas[1])
    at_m: float  # world coordinate of the opening's centre along the wall (x for north/south, y otherwise)
    width_m: float  # opening width, metres
    height_m: float  # opening height above the floor, metres


@dataclass(frozen=True)
class Decoration:
    """Something on a wall (picture, poster, ...) or standing against it (shelf, cabinet, desk)."""

    id: int  # unique id in the world; also the landmark id in landmarks.csv
    kind: str  # one of WALL_KINDS or FURNITURE_KINDS
    area: str  # area whose wall holds it
    side: str  # which wall of the area: south, east, north, west
    at_m: float  # world coordinate of its centre along the wall (x for north/south walls, y for east/west)
    z_m: float  # height of its centre above the floor (furniture: half its height), metres
    size_m: tuple[float, ...]  # wall items: (width, height); furniture: (width, depth, height), metres
    image: str | None  # photograph name for pictures (textures.PHOTOS), else None
    colour: RGB  # main colour (frame, background, carcass)
    seed: int  # seed of its procedural artwork

    @property
    def is_furniture(self) -> bool:
        """True for shelves, cabinets and desks (3D boxes on the floor)."""
        return self.kind in FURNITURE_KINDS


@dataclass(frozen=True)
class Trajectory:
    """A named walk through the world: floor-plan waypoints joined by a smoothed path at constant speed."""

    name: str  # unique name within the world
    waypoints_m: Array  # (N, 2) float64 floor-plan points (x, y), metres, N >= 2
    speed_mps: float  # walking speed along the path, m/s
    description: str  # one line shown by ``generate --list``


@dataclass(frozen=True)
class World:
    """A whole synthetic world as loaded from its YAML file."""

    name: str  # world name (the file stem)
    description: str  # one line
    seed: int  # seed of every random choice in the world (scatter, artwork)
    areas: tuple[Area, ...]  # rooms and corridors
    doors: tuple[Door, ...]  # openings between touching areas
    decorations: tuple[Decoration, ...]  # explicit plus scattered decorations, ids unique
    trajectories: tuple[Trajectory, ...]  # named walks
    min_clearance_m: float  # smallest allowed distance between a camera path and a wall or furniture, metres
    source: Path | None = field(default=None, compare=False)  # file it was read from

    def area(self, name: str) -> Area:
        """The area called ``name``; raises ConfigError when there is none."""
        for a in self.areas:
            if a.name == name:
                return a
        raise ConfigError(f"world {self.name!r} has no area {name!r} (areas: {[a.name for a in self.areas]})")

    def trajectory(self, name: str) -> Trajectory:
        """The trajectory called ``name``; raises ConfigError when there is none."""
        for t in self.trajectories:
            if t.name == name:
                return t
        names = [t.name for t in self.trajectories]
        raise ConfigError(f"world {self.name!r} has no trajectory {name!r} (trajectories: {names})")

    def area_at(self, x: float, y: float) -> str | None:
        """Name of the area holding the floor-plan point (x, y), or None when outside every area."""
        for a in self.areas:
            if a.contains(x, y):
                return a.name
        return None

    def openings(self, area: str, side: str) -> list[tuple[float, float, float]]:
        """Door openings in one wall as (at_m, width_m, height_m) tuples."""
        out = []
        for d in self.doors:
            if (d.areas[0] == area and d.side == side) or (d.areas[1] == area and d.side == _OPPOSITE[side]):
                out.append((d.at_m, d.width_m, d.height_m))
        return out


_OPPOSITE = {"south": "north", "north": "south", "east": "west", "west": "east"}


# ------------------------------------------------------------------------------------------------ wall frames


@dataclass(frozen=True)
class WallFrame:
    """Texture frame of one wall, seen from inside its area.

    A point at texture coordinates (u, v) metres (u to the right, v downwards as seen from inside the area,
    origin at the top-left corner of the wall) is ``origin + u * u_axis + v * v_axis`` in the world frame.
    """

    origin: Array  # (3,) top-left corner of the wall, world metres
    u_axis: Array  # (3,) unit vector to the right, world
    v_axis: Array  # (3,) unit vector downwards (= -z), world
    length_m: float  # wall length, metres
    height_m: float  # wall height, metres
    start_m: float  # world coordinate along the wall axis at u = 0
    sign: float  # +1 when u grows with the world coordinate along the wall, -1 otherwise

    def u_of(self, at_m: float) -> float:
        """Texture u (metres) of the world coordinate ``at_m`` along the wall."""
        return self.sign * (at_m - self.start_m)

    def point(self, u_m: float, z_m: float) -> Array:
        """World point (3,) at texture coordinate u (metres) and height z (metres) on the wall."""
        return self.origin + u_m * self.u_axis + (self.height_m - z_m) * self.v_axis

    @property
    def inward(self) -> Array:
        """Unit normal (3,) pointing into the area (towards a viewer inside)."""
        return np.cross(self.v_axis, self.u_axis)


def wall_frame(area: Area, side: str) -> WallFrame:
    """The :class:`WallFrame` of wall ``side`` of ``area``."""
    x0, y0, x1, y1 = area.box_m
    h = area.height_m
    down = np.array([0.0, 0.0, -1.0])
    if side == "north":
        return WallFrame(np.array([x0, y1, h]), np.array([1.0, 0, 0]), down, x1 - x0, h, x0, 1.0)
    if side == "south":
        return WallFrame(np.array([x1, y0, h]), np.array([-1.0, 0, 0]), down, x1 - x0, h, x1, -1.0)
    if side == "west":
        return WallFrame(np.array([x0, y0, h]), np.array([0, 1.0, 0]), down, y1 - y0, h, y0, 1.0)
    if side == "east":
        return WallFrame(np.array([x1, y1, h]), np.array([0, -1.0, 0]), down, y1 - y0, h, y1, -1.0)
    raise ConfigError(f"unknown wall side {side!r}; choose one of {SIDES}")


def furniture_box(world: World, deco: Decoration) -> tuple[Array, Array]:
    """Floor-plan footprint and height of a piece of furniture.

    Returns:
        ``(corners, height)``: corners (4, 2) float64 floor-plan rectangle, metres, ordered front-left,
        front-right, back-right, back-left as seen from inside the area facing the wall; and a (1,) array
        with its height in metres.
    """
    wf = wall_frame(world.area(deco.area), deco.side)
    w, d, h = deco.size_m
    u = wf.u_of(deco.at_m)
    n = wf.inward[:2]
    ua = wf.u_axis[:2]
    base = wf.origin[:2] + u * ua
    fl = base - 0.5 * w * ua + d * n
    fr = base + 0.5 * w * ua + d * n
    br = base + 0.5 * w * ua
    bl = base - 0.5 * w * ua
    return np.array([fl, fr, br, bl]), np.array([h])


def wall_segments(world: World) -> Array:
    """Every solid stretch of wall on the floor plan (door openings removed).

    Returns:
        (M, 2, 2) float64 segments ((x0, y0), (x1, y1)), metres.
    """
    segs: list[Array] = []
    for area in world.areas:
        for side in SIDES:
            wf = wall_frame(area, side)
            cuts = sorted(
                (wf.u_of(at) - w / 2, wf.u_of(at) + w / 2) for at, w, _ in world.openings(area.name, side)
            )
            start = 0.0
            for a, b in [*cuts, (wf.length_m, wf.length_m)]:
                if a > start + _EPS:
                    p = wf.origin[:2] + start * wf.u_axis[:2]
                    q = wf.origin[:2] + a * wf.u_axis[:2]
                    segs.append(np.array([p, q]))
                start = max(start, b)
    return np.array(segs).reshape(-1, 2, 2)


def _point_segment_distance(points: Array, segs: Array) -> Array:
    """Distance (N,) from each point (N, 2) to the nearest of the segments (M, 2, 2)."""
    if len(segs) == 0:
        return np.full(len(points), np.inf)
    a = segs[None, :, 0, :]
    ab = segs[None, :, 1, :] - a
    ap = points[:, None, :] - a
    t = np.clip(np.sum(ap * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-12), 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab, axis=2)
    return d.min(axis=1)


def obstacle_distance(world: World, points: Array) -> Array:
    """Floor-plan distance (N,) in metres from each point (N, 2) to the nearest wall or furniture edge."""
    segs = [wall_segments(world)]
    for deco in world.decorations:
        if deco.is_furniture:
            c, _ = furniture_box(world, deco)
            segs.append(np.array([[c[i], c[(i + 1) % 4]] for i in range(4)]))
    return _point_segment_distance(np.asarray(points, np.float64).reshape(-1, 2), np.concatenate(segs))


# ----------------------------------------------------------------------------------------------- YAML loading


def _colour(value: Any, where: str, path: Path) -> RGB:
    if isinstance(value, str) and value.startswith("#") and len(value) == 7:
        return (int(value[1:3], 16), int(value[3:5], 16), int(value[5:7], 16))
    if isinstance(value, list | tuple) and len(value) == 3 and all(isinstance(v, int | float) for v in value):
        c = tuple(int(np.clip(v, 0, 255)) for v in value)
        return (c[0], c[1], c[2])
    raise InputError(path, f"{where}: colour must be [r, g, b] (0-255) or '#rrggbb', got {value!r}")


def _check_keys(d: Any, allowed: set[str], required: set[str], where: str, path: Path) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise InputError(path, f"{where}: expected a mapping, got {type(d).__name__}")
    unknown = set(d) - allowed
    if unknown:
        raise InputError(path, f"{where}: unknown key(s) {sorted(unknown)} (allowed: {sorted(allowed)})")
    missing = required - set(d)
    if missing:
        raise InputError(path, f"{where}: missing key(s) {sorted(missing)}")
    return d


def _num(
    d: dict[str, Any], key: str, default: float | None, where: str, path: Path, positive: bool = True
) -> float:
    v = d.get(key, default)
    if v is None:
        raise InputError(path, f"{where}: missing {key}")
    if not isinstance(v, int | float) or not math.isfinite(v) or (positive and v <= 0):
        raise InputError(path, f"{where}: {key} must be a {'positive ' if positive else ''}number, got {v!r}")
    return float(v)


def _style(d: Any, default: SurfaceStyle, where: str, path: Path) -> SurfaceStyle:
    if d is None:
        return default
    d = _check_keys(d, {"texture", "colour"}, set(), where, path)
    tex = d.get("texture", default.texture)
    if tex not in textures.SURFACES:
        raise InputError(path, f"{where}: unknown texture {tex!r} (choose from {sorted(textures.SURFACES)})")
    colour = _colour(d["colour"], where, path) if "colour" in d else default.colour
    return SurfaceStyle(tex, colour)


_DEFAULT_WALL = SurfaceStyle("plaster", (200, 196, 186))
_DEFAULT_FLOOR = SurfaceStyle("wood", (140, 105, 70))
_DEFAULT_CEILING = SurfaceStyle("ceiling", (228, 228, 224))


def _parse_area(d: Any, i: int, default_h: float, path: Path) -> Area:
    where = f"areas[{i}]"
    d = _check_keys(
        d,
        {"name", "box_m", "height_m", "wall", "floor", "ceiling", "exposure", "scatter"},
        {"name", "box_m"},
        where,
        path,
    )
    box = d["box_m"]
    if not (isinstance(box, list) and len(box) == 4 and all(isinstance(v, int | float) for v in box)):
        raise InputError(path, f"{where}: box_m must be [x_min, y_min, x_max, y_max], got {box!r}")
    x0, y0, x1, y1 = (float(v) for v in box)
    if x1 - x0 < 1.5 or y1 - y0 < 1.5:
        raise InputError(path, f"{where}: box_m {box} is smaller than 1.5 m on a side")
    sc = _check_keys(
        d.get("scatter", {}) or {},
        {"pictures", "posters", "blobs", "clocks"},
        set(),
        f"{where}.scatter",
        path,
    )
    for k, v in sc.items():
        if not isinstance(v, int) or v < 0:
            raise InputError(path, f"{where}.scatter.{k} must be a non-negative integer, got {v!r}")
    return Area(
        name=str(d["name"]),
        box_m=(x0, y0, x1, y1),
        height_m=_num(d, "height_m", default_h, where, path),
        wall=_style(d.get("wall"), _DEFAULT_WALL, f"{where}.wall", path),
        floor=_style(d.get("floor"), _DEFAULT_FLOOR, f"{where}.floor", path),
        ceiling=_style(d.get("ceiling"), _DEFAULT_CEILING, f"{where}.ceiling", path),
        exposure=_num(d, "exposure", 1.0, where, path),
        scatter=Scatter(**sc),
    )


def _shared_side(a: Area, b: Area) -> tuple[str, float, float] | None:
    """Side of ``a`` that touches ``b`` and the overlap interval along it, or None."""
    ax0, ay0, ax1, ay1 = a.box_m
    bx0, by0, bx1, by1 = b.box_m
    tol = 1e-3
    if abs(ax1 - bx0) < tol or abs(ax0 - bx1) < tol:
        lo, hi = max(ay0, by0), min(ay1, by1)
        if hi - lo > tol:
            return ("east" if abs(ax1 - bx0) < tol else "west", lo, hi)
    if abs(ay1 - by0) < tol or abs(ay0 - by1) < tol:
        lo, hi = max(ax0, bx0), min(ax1, bx1)
        if hi - lo > tol:
            return ("north" if abs(ay1 - by0) < tol else "south", lo, hi)
    return None


def _parse_door(d: Any, i: int, areas: dict[str, Area], path: Path) -> Door:
    where = f"doors[{i}]"
    d = _check_keys(d, {"between", "at_m", "width_m", "height_m"}, {"between"}, where, path)
    names = d["between"]
    if not (isinstance(names, list) and len(names) == 2 and all(n in areas for n in names)):
        raise InputError(path, f"{where}: between must name two areas of the world, got {names!r}")
    a, b = areas[names[0]], areas[names[1]]
    shared = _shared_side(a, b)
    if shared is None:
        raise InputError(path, f"{where}: areas {names} do not share a wall")
    side, lo, hi = shared
    width = _num(d, "width_m", 1.3, where, path)
    height = _num(d, "height_m", 2.1, where, path)
    at = _num(d, "at_m", 0.5 * (lo + hi), where, path, positive=False)
    if at - width / 2 < lo - _EPS or at + width / 2 > hi + _EPS:
        raise InputError(
            path,
            f"{where}: opening {at - width / 2:.2f}..{at + width / 2:.2f} m leaves the "
            f"shared wall {lo:.2f}..{hi:.2f} m",
        )
    if height > min(a.height_m, b.height_m) - 0.1:
        raise InputError(path, f"{where}: height_m {height} leaves less than 0.1 m of wall above the door")
    return Door((a.name, b.name), side, at, width, height)


def _parse_decoration(d: Any, i: int, world_seed: int, areas: dict[str, Area], path: Path) -> Decoration:
    where = f"decorations[{i}]"
    d = _check_keys(
        d,
        {"kind", "area", "wall", "at_m", "z_m", "size_m", "image", "colour", "seed"},
        {"kind", "area", "wall", "at_m", "size_m"},
        where,
        path,
    )
    kind = d["kind"]
    if kind not in WALL_KINDS + FURNITURE_KINDS:
        raise InputError(path, f"{where}: unknown kind {kind!r} (choose from {WALL_KINDS + FURNITURE_KINDS})")
    if d["area"] not in areas:
        raise InputError(path, f"{where}: unknown area {d['area']!r}")
    area = areas[d["area"]]
    side = d["wall"]
    if side not in SIDES:
        raise InputError(path, f"{where}: wall must be one of {SIDES}, got {side!r}")
    size = d["size_m"]
    n = 3 if kind in FURNITURE_KINDS else 2
    if not (
        isinstance(size, list) and len(size) == n and all(isinstance(v, int | float) and v > 0 for v in size)
    ):
        dims = "[width, depth, height]" if n == 3 else "[width, height]"
        raise InputError(path, f"{where}: size_m must be {dims} in metres, got {size!r}")
    size_t = tuple(float(v) for v in size)
    at = _num(d, "at_m", None, where, path, positive=False)
    wf = wall_frame(area, side)
    u = wf.u_of(at)
    if u - size_t[0] / 2 < -_EPS or u + size_t[0] / 2 > wf.length_m + _EPS:
        raise InputError(path, f"{where}: does not fit on the {side} wall of {area.name}")
    if kind in FURNITURE_KINDS:
        z = size_t[2] / 2
        if size_t[2] > area.height_m - 0.05:
            raise InputError(path, f"{where}: taller than the room")
    else:
        z = _num(d, "z_m", 1.4, where, path)
        if z - size_t[1] / 2 < 0 or z + size_t[1] / 2 > area.height_m:
            raise InputError(path, f"{where}: does not fit between floor and ceiling")
    image = d.get("image")
    if kind == "picture":
        image = image or textures.PHOTOS[i % len(textures.PHOTOS)]
        if image not in textures.PHOTOS:
            raise InputError(
                path, f"{where}: unknown image {image!r} (bundled: {', '.join(textures.PHOTOS)})"
            )
    default_colour = {
        "picture": (60, 45, 35),
        "poster": (235, 225, 200),
        "blob": (30, 30, 35),
        "clock": (40, 40, 40),
        "window": (235, 235, 230),
        "whiteboard": (240, 240, 240),
        "shelf": (150, 110, 75),
        "cabinet": (190, 185, 175),
        "desk": (165, 125, 85),
    }[kind]
    colour = _colour(d["colour"], where, path) if "colour" in d else default_colour
    seed = int(d.get("seed", world_seed * 1000 + i))
    return Decoration(-1, kind, area.name, side, at, z, size_t, image, colour, seed)


def _wall_rect(world_areas: dict[str, Area], deco: Decoration) -> tuple[float, float, float, float]:
    """(u0, u1, z0, z1) occupied on its wall by a decoration (furniture spans floor to its top)."""
    wf = wall_frame(world_areas[deco.area], deco.side)
    u = wf.u_of(deco.at_m)
    w = deco.size_m[0]
    if deco.is_furniture:
        return (u - w / 2, u + w / 2, 0.0, deco.size_m[2])
    h = deco.size_m[1]
    return (u - w / 2, u + w / 2, deco.z_m - h / 2, deco.z_m + h / 2)


def _overlaps(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float], margin: float
) -> bool:
    return not (
        a[1] + margin <= b[0] or b[1] + margin <= a[0] or a[3] + margin <= b[2] or b[3] + margin <= a[2]
    )


def _scatter(
    area: Area,
    areas: dict[str, Area],
    doors: list[Door],
    placed: list[Decoration],
    rng: np.random.Generator,
    photo_order: list[str],
) -> list[Decoration]:
    """Place the area's scattered decorations on free wall space (seeded rejection sampling)."""
    sides = list(SIDES)
    lengths = np.array([wall_frame(area, s).length_m for s in sides])
    out: list[Decoration] = []
    wanted = (
        ["picture"] * area.scatter.pictures
        + ["poster"] * area.scatter.posters
        + ["blob"] * area.scatter.blobs
        + ["clock"] * area.scatter.clocks
    )
    occupied: dict[str, list[tuple[float, float, float, float]]] = {s: [] for s in sides}
    for deco in placed:
        if deco.area == area.name:
            occupied[deco.side].append(_wall_rect(areas, deco))
    for side in sides:
        wf = wall_frame(area, side)
        for d in doors:
            if (d.areas[0] == area.name and d.side == side) or (
                d.areas[1] == area.name and d.side == _OPPOSITE[side]
            ):
                u = wf.u_of(d.at_m)
                occupied[side].append(
                    (u - d.width_m / 2 - 0.12, u + d.width_m / 2 + 0.12, 0.0, d.height_m + 0.15)
                )
    for kind in wanted:
        for _ in range(60):
            side = sides[int(rng.choice(4, p=lengths / lengths.sum()))]
            wf = wall_frame(area, side)
            if kind == "picture":
                w = rng.uniform(0.5, 1.0)
                h = w * rng.uniform(0.65, 1.3)
            elif kind == "poster":
                w = rng.uniform(0.45, 0.75)
                h = w * rng.uniform(1.25, 1.5)
            elif kind == "blob":
                w = rng.uniform(0.14, 0.34)
                h = w * rng.uniform(0.6, 1.4)
            else:
                w = h = rng.uniform(0.28, 0.4)
            z_hi = min(area.height_m - h / 2 - 0.15, 2.0)
            z_lo = max(h / 2 + 0.6, 0.9)
            if z_hi <= z_lo or wf.length_m < w + 0.4:
                continue
            u = rng.uniform(w / 2 + 0.2, wf.length_m - w / 2 - 0.2)
            z = rng.uniform(z_lo, z_hi)
            rect = (u - w / 2, u + w / 2, z - h / 2, z + h / 2)
            if any(_overlaps(rect, r, 0.12) for r in occupied[side]):
                continue
            occupied[side].append(rect)
            at = wf.start_m + wf.sign * u
            image = photo_order[len(placed) % len(photo_order)] if kind == "picture" else None
            colour = {
                "picture": tuple(
                    int(c) for c in rng.choice([[60, 45, 35], [20, 20, 20], [180, 150, 80], [235, 235, 235]])
                ),
                "poster": tuple(int(c) for c in rng.integers(40, 240, 3)),
                "blob": tuple(
                    int(c)
                    for c in rng.choice(
                        [
                            [25, 25, 30],
                            [200, 40, 40],
                            [30, 60, 170],
                            [240, 190, 30],
                            [245, 245, 245],
                            [20, 120, 60],
                        ]
                    )
                ),
                "clock": (40, 40, 40),
            }[kind]
            deco = Decoration(
                -1,
                kind,
                area.name,
                side,
                float(at),
                float(z),
                (float(w), float(h)),
                image,
                (colour[0], colour[1], colour[2]),
                int(rng.integers(2**31)),
            )
            out.append(deco)
            placed = [*placed, deco]
            break
        else:
            log.debug("area %s: no free wall space for a scattered %s", area.name, kind)
    return out


def _parse_trajectory(d: Any, i: int, path: Path) -> Trajectory:
    where = f"trajectories[{i}]"
    d = _check_keys(
        d, {"name", "speed_mps", "waypoints_m", "description"}, {"name", "waypoints_m"}, where, path
    )
    wp = d["waypoints_m"]
    try:
        arr = np.asarray(wp, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.zeros((0,))
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2 or not np.all(np.isfinite(arr)):
        raise InputError(path, f"{where}: waypoints_m must be a list of at least two [x, y] points")
    speed = _num(d, "speed_mps", 0.7, where, path)
    if not 0.05 <= speed <= 3.0:
        raise InputError(path, f"{where}: speed_mps {speed} outside 0.05..3 m/s")
    return Trajectory(str(d["name"]), arr, speed, str(d.get("description", "")))


def resolve_world_path(world: str | Path) -> Path:
    """File of a world given by name (a file in :func:`worlds_dir`) or by path."""
    p = Path(world)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise InputError(p, "world file does not exist")
        return p
    cand = worlds_dir() / f"{world}.yaml"
    if not cand.is_file():
        raise ConfigError(f"unknown world {world!r}; known worlds: {', '.join(list_worlds()) or 'none'}")
    return cand


def list_worlds() -> list[str]:
    """Names of the worlds shipped in :func:`worlds_dir`, sorted."""
    d = worlds_dir()
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def load_world(world: str | Path) -> World:
    """Read and validate a world file.

    Args:
        world: a world name from :func:`list_worlds` or a path to a YAML file.

    Returns:
        The :class:`World`, with scattered decorations placed and every decoration numbered.

    Raises:
        InputError: the file is missing, not YAML, or has an unknown/missing/invalid key (named).
        ConfigError: ``world`` names no shipped world.
    """
    path = resolve_world_path(world)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(path, f"cannot read world file: {exc}") from exc
    raw = _check_keys(
        raw,
        {
            "name",
            "description",
            "seed",
            "height_m",
            "min_clearance_m",
            "areas",
            "doors",
            "decorations",
            "trajectories",
        },
        {"areas", "trajectories"},
        "world",
        path,
    )
    seed = int(raw.get("seed", 0))
    default_h = _num(raw, "height_m", 2.6, "world", path)
    if not isinstance(raw["areas"], list) or not raw["areas"]:
        raise InputError(path, "areas: expected a non-empty list")
    areas_l = [_parse_area(a, i, default_h, path) for i, a in enumerate(raw["areas"])]
    areas = {a.name: a for a in areas_l}
    if len(areas) != len(areas_l):
        raise InputError(path, "areas: names must be unique")
    for i, a in enumerate(areas_l):
        for b in areas_l[i + 1 :]:
            if (
                min(a.box_m[2], b.box_m[2]) - max(a.box_m[0], b.box_m[0]) > 1e-3
                and min(a.box_m[3], b.box_m[3]) - max(a.box_m[1], b.box_m[1]) > 1e-3
            ):
                raise InputError(path, f"areas {a.name!r} and {b.name!r} overlap")
    doors = [_parse_door(d, i, areas, path) for i, d in enumerate(raw.get("doors") or [])]
    explicit = [
        _parse_decoration(d, i, seed, areas, path) for i, d in enumerate(raw.get("decorations") or [])
    ]
    rng = np.random.default_rng(seed)
    photo_order = [str(p) for p in rng.permutation(list(textures.PHOTOS))]
    decos = list(explicit)
    for area in areas_l:
        decos += _scatter(
            area, areas, doors, decos, np.random.default_rng([seed, areas_l.index(area)]), photo_order
        )
    decos = [
        Decoration(
            i,
            *(
                getattr(d, f)
                for f in ("kind", "area", "side", "at_m", "z_m", "size_m", "image", "colour", "seed")
            ),
        )
        for i, d in enumerate(decos)
    ]
    trajs = [_parse_trajectory(t, i, path) for i, t in enumerate(raw["trajectories"] or [])]
    if len({t.name for t in trajs}) != len(trajs) or not trajs:
        raise InputError(path, "trajectories: need at least one, with unique names")
    w = World(
        name=str(raw.get("name", path.stem)),
        description=str(raw.get("description", "")),
        seed=seed,
        areas=tuple(areas_l),
        doors=tuple(doors),
        decorations=tuple(decos),
        trajectories=tuple(trajs),
        min_clearance_m=_num(raw, "min_clearance_m", 0.6, "world", path),
        source=path,
    )
    for t in trajs:
        for p in t.waypoints_m:
            if w.area_at(float(p[0]), float(p[1])) is None:
                raise InputError(
                    path, f"trajectory {t.name!r}: waypoint {p.tolist()} lies outside every area"
                )
    return w


# ------------------------------------------------------------------------------------------------- the camera


@dataclass(frozen=True)
class CameraConfig:
    """The simulated rectified stereo camera and how it is carried."""

    width: int = 640  # image width, pixels
    height: int = 480  # image height, pixels
    focal_px: float = 400.0  # focal length of both rectified cameras, pixels
    cx_px: float | None = None  # principal point x, pixels (None: (width - 1) / 2)
    cy_px: float | None = None  # principal point y, pixels (None: (height - 1) / 2)
    baseline_m: float = 0.12  # stereo baseline, metres (right camera at +x of the left one)
    rate_hz: float = 20.0  # frame rate, frames per second
    height_m: float = 1.2  # height of the left camera above the floor, metres
    tilt_deg: float = 0.0  # fixed downward tilt of the optical axis (mounting pitch), degrees; < 0 looks up
    yaw_smoothing_s: float = 0.6  # Gaussian sigma of the heading smoothing, seconds
    corner_rounding: int = 4  # Chaikin corner-cutting iterations applied to the waypoint polyline
    pitch_wobble_deg: float = 1.5  # amplitude of the slow pitch oscillation, degrees
    roll_wobble_deg: float = 1.0  # amplitude of the slow roll oscillation, degrees
    yaw_wobble_deg: float = 1.0  # amplitude of the slow yaw oscillation added to the heading, degrees
    bob_m: float = 0.015  # amplitude of the walking height oscillation, metres
    bob_hz: float = 1.8  # walking step frequency of the height oscillation, Hz

    def __post_init__(self) -> None:
        positive = ("focal_px", "baseline_m", "rate_hz", "height_m")
        for name in positive:
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigError(f"camera.{name} must be a positive number, got {getattr(self, name)!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and 16 <= value <= 8192):
                raise ConfigError(
                    f"camera.{name} must be an integer number of pixels in [16, 8192], got {value!r}"
                )
        for name, size in (("cx_px", self.width), ("cy_px", self.height)):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(float(value)) and 0.0 <= float(value) <= size - 1):
                raise ConfigError(f"camera.{name} must lie in the image, [0, {size - 1}] px, got {value!r}")
        if not (np.isfinite(float(self.tilt_deg)) and abs(float(self.tilt_deg)) <= 60.0):
            raise ConfigError(
                f"camera.tilt_deg must be a number of degrees in [-60, 60], got {self.tilt_deg!r}"
            )
        others = (
            "yaw_smoothing_s",
            "pitch_wobble_deg",
            "roll_wobble_deg",
            "yaw_wobble_deg",
            "bob_m",
            "bob_hz",
        )
        for name in others:
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f"camera.{name} must be a number >= 0, got {getattr(self, name)!r}")
        if float(self.bob_m) >= float(self.height_m):
            raise ConfigError(
                f"camera.bob_m {self.bob_m} must be below camera.height_m {self.height_m}: the camera would go "
                "through the floor at the bottom of its rise and fall"
            )
        if not (isinstance(self.corner_rounding, (int, np.integer)) and 0 <= self.corner_rounding <= 10):
            raise ConfigError(
                f"camera.corner_rounding must be an integer in [0, 10], got {self.corner_rounding!r}"
            )

    @property
    def cx(self) -> float:
        """Principal point x in pixels."""
        return (self.width - 1) / 2.0 if self.cx_px is None else float(self.cx_px)

    @property
    def cy(self) -> float:
        """Principal point y in pixels."""
        return (self.height - 1) / 2.0 if self.cy_px is None else float(self.cy_px)

    @property
    def K(self) -> Array:
        """(3, 3) float64 intrinsic matrix of both rectified cameras."""
        return np.array([[self.focal_px, 0.0, self.cx], [0.0, self.focal_px, self.cy], [0.0, 0.0, 1.0]])

    @property
    def T_left_right(self) -> Array:
        """(4, 4) pose of the right camera in the left camera frame (pure +x translation by the baseline)."""
        T = np.eye(4)
        T[0, 3] = self.baseline_m
        return T


def _chaikin(points: Array, iterations: int) -> Array:
    """Corner cutting of an open polyline (N, 2) that keeps both end points."""
    p = points
    for _ in range(iterations):
        q = 0.75 * p[:-1] + 0.25 * p[1:]
        r = 0.25 * p[:-1] + 0.75 * p[1:]
        mid = np.empty((2 * len(q), 2))
        mid[0::2], mid[1::2] = q, r
        p = np.vstack([p[:1], mid, p[-1:]])
    return p


def _gaussian_smooth(x: Array, sigma_samples: float) -> Array:
    """1D Gaussian smoothing with edge replication."""
    if sigma_samples <= 0:
        return x.copy()
    r = int(3 * sigma_samples) + 1
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_samples) ** 2)
    k /= k.sum()
    padded = np.concatenate([np.full(r, x[0]), x, np.full(r, x[-1])])
    return np.convolve(padded, k, mode="valid")


def camera_path(traj: Trajectory, cam: CameraConfig) -> tuple[Array, Array]:
    """Floor-plan positions and smoothed heading of the camera at every frame.

    Returns:
        ``(xy, yaw)``: (N, 2) float64 floor-plan positions in metres (spacing ``speed / rate``) and (N,) float64
        heading in radians (0 = looking along +x, counter-clockwise positive), N >= 1.
    """
    path = _chaikin(traj.waypoints_m, cam.corner_rounding)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    path = path[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    step = traj.speed_mps / cam.rate_hz
    n = int(np.floor(s[-1] / step)) + 1
    si = np.arange(n) * step
    xy = np.stack([np.interp(si, s, path[:, 0]), np.interp(si, s, path[:, 1])], axis=1)
    # Heading from a look-ahead direction on the dense path, then smoothed over time so that turns start
    # before corners, like a person turning their head.
    ahead = np.minimum(si + 0.25, s[-1])
    back = np.maximum(si - 0.25, 0.0)
    d = np.stack(
        [
            np.interp(ahead, s, path[:, 0]) - np.interp(back, s, path[:, 0]),
            np.interp(ahead, s, path[:, 1]) - np.interp(back, s, path[:, 1]),
        ],
        axis=1,
    )
    yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    yaw = _gaussian_smooth(yaw, cam.yaw_smoothing_s * cam.rate_hz)
    return xy, yaw


def look_at(eye_w: ArrayLike, target_w: ArrayLike) -> Array:
    """Pose T_world_cam (4, 4) of a level camera (no roll) at ``eye_w`` (3,) looking at ``target_w`` (3,).

    OpenCV camera axes: z towards the target, x to the right, y downwards (world z is up).
    """
    eye = np.asarray(eye_w, np.float64).reshape(3)
    z = np.asarray(target_w, np.float64).reshape(3) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-9:
        raise ConfigError("look_at: the viewing direction is vertical; the camera roll is undefined")
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


def camera_poses(traj: Trajectory, cam: CameraConfig, seed: int = 0) -> tuple[Array, Array]:
    """Timestamps and left-camera poses of a trajectory.

    The camera looks along the smoothed path heading, ``cam.height_m`` above the floor and tilted down by
    ``cam.tilt_deg``, with small seeded pitch, roll, yaw and height oscillations (walking wobble).

    Returns:
        ``(t, T_world_cam)``: (N,) float64 timestamps in seconds (frame i at i / rate) and (N, 4, 4) float64
        poses T_world_leftcam, OpenCV camera axes (x right, y down, z forward).
    """
    xy, yaw = camera_path(traj, cam)
    n = len(xy)
    t = np.arange(n) / cam.rate_hz
    rng = np.random.default_rng([seed, 7])
    ph = rng.uniform(0, 2 * np.pi, 4)
    fr = rng.uniform(0.8, 1.25, 3)
    # Positive pitch turns the optical axis up (the rotation below), so the downward tilt enters negated.
    tilt = np.deg2rad(cam.tilt_deg)
    pitch = np.deg2rad(cam.pitch_wobble_deg) * np.sin(2 * np.pi * 0.23 * fr[0] * t + ph[0]) - tilt
    roll = np.deg2rad(cam.roll_wobble_deg) * np.sin(2 * np.pi * 0.31 * fr[1] * t + ph[1])
    yaw = yaw + np.deg2rad(cam.yaw_wobble_deg) * np.sin(2 * np.pi * 0.17 * fr[2] * t + ph[2])
    z = cam.height_m + cam.bob_m * np.sin(2 * np.pi * cam.bob_hz * t + ph[3])
    T = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        c, s_ = np.cos(yaw[i]), np.sin(yaw[i])
        # Level camera looking along the heading: columns are the camera x (right), y (down), z (forward)
        # axes in the world frame.
        R0 = np.array([[s_, 0.0, c], [-c, 0.0, s_], [0.0, -1.0, 0.0]])
        cp, sp = np.cos(pitch[i]), np.sin(pitch[i])
        cr, sr = np.cos(roll[i]), np.sin(roll[i])
        Rx = np.array([[1.0, 0, 0], [0, cp, -sp], [0, sp, cp]])
        Rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1.0]])
        T[i, :3, :3] = R0 @ Rx @ Rz
        T[i, :3, 3] = (xy[i, 0], xy[i, 1], z[i])
    return t, T


#: The camera's highest point must stay this far below a ceiling or the top of a door, metres.
_HEADROOM_M = 0.05


def check_clearance(world: World, traj: Trajectory, cam: CameraConfig) -> float:
    """Smallest floor-plan distance (m) from the camera path to a wall or furniture.

    Raises:
        ConfigError: when it is below ``world.min_clearance_m``, the path leaves every area, or the camera's
            highest point (``cam.height_m + cam.bob_m``) is within 5 cm of a ceiling it walks under or of the
            top of a door it walks through.
    """
    xy, _ = camera_path(traj, cam)
    d = obstacle_distance(world, xy)
    i = int(np.argmin(d))
    if d[i] < world.min_clearance_m - 1e-9:
        raise ConfigError(
            f"world {world.name!r} trajectory {traj.name!r}: frame {i} at ({xy[i, 0]:.2f}, {xy[i, 1]:.2f}) m is "
            f"{d[i]:.2f} m from a wall or furniture (minimum {world.min_clearance_m} m: the world file's "
            f"min_clearance_m; a door jamb counts as a wall, so a door narrower than {2 * world.min_clearance_m:g} m "
            "needs a lower value)"
        )
    top = float(cam.height_m + cam.bob_m)  # the highest the camera gets above the floor
    prev: str | None = None  # the area of the previous frame
    for k, p in enumerate(xy):
        name = world.area_at(float(p[0]), float(p[1]))
        if name is None:
            raise ConfigError(f"world {world.name!r} trajectory {traj.name!r}: frame {k} leaves every area")
        if name == prev:
            continue
        if prev is not None:
            # The camera passes from one area into the next through one of the doors between them.
            doors = [d.height_m for d in world.doors if set(d.areas) == {name, prev}]
            if doors and top > max(doors) - _HEADROOM_M:
                raise ConfigError(
                    f"world {world.name!r} trajectory {traj.name!r}: frame {k} passes from {prev!r} into "
                    f"{name!r} with the camera up to {top:.2f} m above the floor (camera height_m + bob_m); it "
                    f"must stay 5 cm below the top of the door, {max(doors):g} m"
                )
        if top > world.area(name).height_m - _HEADROOM_M:
            raise ConfigError(
                f"world {world.name!r} trajectory {traj.name!r}: frame {k} is in {name!r} with the camera up to "
                f"{top:.2f} m above the floor (camera height_m + bob_m); it must stay 5 cm below the "
                f"ceiling, {world.area(name).height_m:g} m"
            )
        prev = name
    return float(d[i])
