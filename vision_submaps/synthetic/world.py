"""World model of the synthetic indoor scenes: areas, doors, decorations and trajectories, and their walls.

A world is a set of named *areas* (axis-aligned boxes on the floor plan, each with its own wall, floor and
ceiling appearance), *doors* (openings in the wall two touching areas share), *decorations* (pictures,
posters, blobs, clocks, windows, whiteboards on walls; shelves, cabinets, desks standing against walls) and
named *trajectories* (floor-plan waypoints walked at a constant speed). The world frame has z up and the
floor at z = 0; x and y are floor-plan coordinates in metres.

Worlds are read from YAML by :func:`vision_submaps.synthetic.world_file.load_world`; the walls' texture
frames, the furniture footprints and the distances to obstacles here serve the loader, the renderer and the
camera's clearance check.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError

Array = NDArray[np.float64]
RGB = tuple[int, int, int]

#: Sides of an area box, named for the direction their outward normal points to (north = +y, east = +x).
SIDES: tuple[str, ...] = ("south", "east", "north", "west")
WALL_KINDS: tuple[str, ...] = ("picture", "poster", "blob", "clock", "window", "whiteboard")
FURNITURE_KINDS: tuple[str, ...] = ("shelf", "cabinet", "desk")
_EPS = 1e-6
_OPPOSITE = {"south": "north", "north": "south", "east": "west", "west": "east"}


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

    def opens_in(self, area: str, side: str) -> bool:
        """True when the door is an opening in wall ``side`` of area ``area``."""
        return (self.areas[0] == area and self.side == side) or (
            self.areas[1] == area and self.side == _OPPOSITE[side]
        )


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
        return [(d.at_m, d.width_m, d.height_m) for d in self.doors if d.opens_in(area, side)]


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
