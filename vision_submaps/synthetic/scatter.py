"""Seeded placement of an area's scattered wall decorations (pictures, posters, blobs, clocks).

An area's ``scatter`` asks for a number of decorations of each kind; they are placed by rejection sampling
on the free wall space (away from door openings and from what is already on the wall), with the world's
seeded random generator, so that a world file always gives the same decorations.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from .world import RGB, SIDES, Area, Decoration, Door, wall_frame

log = logging.getLogger(__name__)

Rect = tuple[float, float, float, float]


def _wall_rect(world_areas: dict[str, Area], deco: Decoration) -> Rect:
    """(u0, u1, z0, z1) occupied on its wall by a decoration (furniture spans floor to its top)."""
    wf = wall_frame(world_areas[deco.area], deco.side)
    u = wf.u_of(deco.at_m)
    w = deco.size_m[0]
    if deco.is_furniture:
        return (u - w / 2, u + w / 2, 0.0, deco.size_m[2])
    h = deco.size_m[1]
    return (u - w / 2, u + w / 2, deco.z_m - h / 2, deco.z_m + h / 2)


def _overlaps(a: Rect, b: Rect, margin: float) -> bool:
    return not (
        a[1] + margin <= b[0] or b[1] + margin <= a[0] or a[3] + margin <= b[2] or b[3] + margin <= a[2]
    )


def scatter_decorations(
    area: Area,
    areas: dict[str, Area],
    doors: list[Door],
    placed: list[Decoration],
    rng: np.random.Generator,
    photo_order: list[str],
) -> list[Decoration]:
    """Place the area's scattered decorations on free wall space (seeded rejection sampling).

    Args:
        area: the area.
        areas: every area of the world by name.
        doors: every door of the world.
        placed: the decorations placed so far (explicit ones, and those scattered in earlier areas).
        rng: the area's random generator.
        photo_order: the photographs in the order pictures take them.

    Returns:
        The new decorations (id -1: numbered by the loader), as many of each kind as found room (at most
        60 tries each).
    """
    sides = list(SIDES)
    lengths = np.array([wall_frame(area, s).length_m for s in sides])
    out: list[Decoration] = []
    wanted = (
        ["picture"] * area.scatter.pictures
        + ["poster"] * area.scatter.posters
        + ["blob"] * area.scatter.blobs
        + ["clock"] * area.scatter.clocks
    )
    occupied = _occupied(area, areas, doors, placed)
    for kind in wanted:
        for _ in range(60):
            spot = _free_spot(kind, area, sides, lengths, occupied, rng)
            if spot is None:
                continue
            side, at, z, w, h = spot
            image = photo_order[len(placed) % len(photo_order)] if kind == "picture" else None
            colour = _random_colour(kind, rng)
            deco = Decoration(
                -1,
                kind,
                area.name,
                side,
                float(at),
                float(z),
                (float(w), float(h)),
                image,
                colour,
                int(rng.integers(2**31)),
            )
            out.append(deco)
            placed = [*placed, deco]
            break
        else:
            log.debug("area %s: no free wall space for a scattered %s", area.name, kind)
    return out


def _occupied(
    area: Area, areas: dict[str, Area], doors: list[Door], placed: list[Decoration]
) -> dict[str, list[Rect]]:
    """Per wall of ``area``, what is taken already: decorations placed on it, and its door openings with a
    margin around them."""
    occupied: dict[str, list[Rect]] = {s: [] for s in SIDES}
    for deco in placed:
        if deco.area == area.name:
            occupied[deco.side].append(_wall_rect(areas, deco))
    for side in SIDES:
        wf = wall_frame(area, side)
        for d in doors:
            if d.opens_in(area.name, side):
                u = wf.u_of(d.at_m)
                occupied[side].append(
                    (u - d.width_m / 2 - 0.12, u + d.width_m / 2 + 0.12, 0.0, d.height_m + 0.15)
                )
    return occupied


def _random_size(kind: str, rng: np.random.Generator) -> tuple[float, float]:
    """A random (width, height) in metres for a scattered decoration of ``kind``."""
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
    return w, h


def _free_spot(
    kind: str,
    area: Area,
    sides: list[str],
    lengths: NDArray[np.float64],
    occupied: dict[str, list[Rect]],
    rng: np.random.Generator,
) -> tuple[str, float, float, float, float] | None:
    """One try at a place for a decoration of ``kind``: a wall drawn by length, a size, a position on it.

    Returns:
        ``(side, at_m, z_m, width_m, height_m)``, the place then marked occupied; None when it does not fit
        on the wall or overlaps what is there.
    """
    side = sides[int(rng.choice(4, p=lengths / lengths.sum()))]
    wf = wall_frame(area, side)
    w, h = _random_size(kind, rng)
    z_hi = min(area.height_m - h / 2 - 0.15, 2.0)
    z_lo = max(h / 2 + 0.6, 0.9)
    if z_hi <= z_lo or wf.length_m < w + 0.4:
        return None
    u = rng.uniform(w / 2 + 0.2, wf.length_m - w / 2 - 0.2)
    z = rng.uniform(z_lo, z_hi)
    rect = (u - w / 2, u + w / 2, z - h / 2, z + h / 2)
    if any(_overlaps(rect, r, 0.12) for r in occupied[side]):
        return None
    occupied[side].append(rect)
    at = wf.start_m + wf.sign * u
    return side, at, z, w, h


def _random_colour(kind: str, rng: np.random.Generator) -> RGB:
    """The main colour of a scattered decoration of ``kind``.

    Every kind's draw is made whatever ``kind`` is, so that the generator's stream (and with it every later
    decoration) stays as it was.
    """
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
    return (colour[0], colour[1], colour[2])
