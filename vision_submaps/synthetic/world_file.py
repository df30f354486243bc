"""Reading world files: the YAML format of ``docs/synthetic_worlds.md`` into a validated :class:`World`.

The worlds shipped with the project live in ``sequences/worlds/``. Loading validates everything and raises
:class:`~vision_submaps.core.errors.InputError` naming the file and the offending key; the scattered
decorations are placed (:mod:`vision_submaps.synthetic.scatter`) and every decoration is numbered.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vision_submaps.core.errors import ConfigError, InputError

from . import textures
from .scatter import scatter_decorations
from .world import (
    _EPS,
    FURNITURE_KINDS,
    RGB,
    SIDES,
    WALL_KINDS,
    Area,
    Decoration,
    Door,
    Scatter,
    SurfaceStyle,
    Trajectory,
    World,
    wall_frame,
)


def worlds_dir() -> Path:
    """Folder of the world files shipped with the project (``sequences/worlds``); ``VISION_SUBMAPS_WORLDS``
    overrides it."""
    env = os.environ.get("VISION_SUBMAPS_WORLDS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "sequences" / "worlds"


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
    raw = _read_world_file(path)
    seed = int(raw.get("seed", 0))
    default_h = _num(raw, "height_m", 2.6, "world", path)
    areas_l = _parse_areas(raw["areas"], default_h, path)
    areas = {a.name: a for a in areas_l}
    doors = [_parse_door(d, i, areas, path) for i, d in enumerate(raw.get("doors") or [])]
    decos = _decorations(raw.get("decorations") or [], seed, areas_l, areas, doors, path)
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


def _read_world_file(path: Path) -> dict[str, Any]:
    """The top-level mapping of a world file, its keys checked."""
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(path, f"cannot read world file: {exc}") from exc
    return _check_keys(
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


def _parse_areas(raw_areas: Any, default_h: float, path: Path) -> list[Area]:
    """The areas of a world file: at least one, names unique, no two overlapping."""
    if not isinstance(raw_areas, list) or not raw_areas:
        raise InputError(path, "areas: expected a non-empty list")
    areas_l = [_parse_area(a, i, default_h, path) for i, a in enumerate(raw_areas)]
    if len({a.name for a in areas_l}) != len(areas_l):
        raise InputError(path, "areas: names must be unique")
    for i, a in enumerate(areas_l):
        for b in areas_l[i + 1 :]:
            if (
                min(a.box_m[2], b.box_m[2]) - max(a.box_m[0], b.box_m[0]) > 1e-3
                and min(a.box_m[3], b.box_m[3]) - max(a.box_m[1], b.box_m[1]) > 1e-3
            ):
                raise InputError(path, f"areas {a.name!r} and {b.name!r} overlap")
    return areas_l


def _decorations(
    raw_decorations: Any,
    seed: int,
    areas_l: list[Area],
    areas: dict[str, Area],
    doors: list[Door],
    path: Path,
) -> list[Decoration]:
    """The explicit decorations of a world file, then each area's scattered ones, numbered in that order."""
    explicit = [_parse_decoration(d, i, seed, areas, path) for i, d in enumerate(raw_decorations)]
    rng = np.random.default_rng(seed)
    photo_order = [str(p) for p in rng.permutation(list(textures.PHOTOS))]
    decos = list(explicit)
    for area in areas_l:
        decos += scatter_decorations(
            area, areas, doors, decos, np.random.default_rng([seed, areas_l.index(area)]), photo_order
        )
    return [
        Decoration(
            i,
            *(
                getattr(d, f)
                for f in ("kind", "area", "side", "at_m", "z_m", "size_m", "image", "colour", "seed")
            ),
        )
        for i, d in enumerate(decos)
    ]
