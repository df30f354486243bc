"""Floor plans and walks of the covisibility streams (:mod:`vision_submaps.synthetic.streams`).

A floor plan is a set of axis-aligned boxes (areas) on the floor, joined by door gaps in the walls they
share; a case is a floor plan, the waypoints the camera walks through and its walking speed. The walks of
the office world share their legs (round room A, out through its door, along the corridor into room B), so
each leg is written once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Waypoints = list[tuple[float, float]]


@dataclass(frozen=True)
class Area:
    """An axis-aligned box of the floor plan (metres)."""

    name: str
    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def contains(self, xy: Array, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether floor-plan points (n, 2) lie strictly inside the box shrunk by ``margin``."""
        xy = np.atleast_2d(xy)
        return (
            (xy[:, 0] > self.x_min + margin)
            & (xy[:, 0] < self.x_max - margin)
            & (xy[:, 1] > self.y_min + margin)
            & (xy[:, 1] < self.y_max - margin)
        )


@dataclass(frozen=True)
class Door:
    """A gap of ``width_m`` centred at ``(x, y)`` in the wall line shared by two areas."""

    x: float
    y: float
    width_m: float
    vertical: bool  # True: the wall is the line x = const (the gap spans y); False: y = const


@dataclass(frozen=True)
class FloorPlan:
    """Areas and doors of a synthetic world."""

    areas: tuple[Area, ...]
    doors: tuple[Door, ...]


def office_plan() -> FloorPlan:
    """Room A (6 x 5 m), a 12 m corridor east of it, room B (5 x 5 m) north of the corridor; 1 m doors."""
    return FloorPlan(
        areas=(
            Area("room_a", 0.0, 0.0, 6.0, 5.0),
            Area("corridor", 6.0, 1.5, 18.0, 3.5),
            Area("room_b", 12.0, 3.5, 17.0, 8.5),
        ),
        doors=(Door(6.0, 2.5, 1.0, vertical=True), Door(14.5, 3.5, 1.0, vertical=False)),
    )


def hall_plan() -> FloorPlan:
    """A single 8 x 6 m room."""
    return FloorPlan(areas=(Area("hall", 0.0, 0.0, 8.0, 6.0),), doors=())


# Legs of the walks in the office world.
_ROUND_ROOM_A: Waypoints = [(1.0, 1.2), (4.5, 1.2), (4.5, 4.0), (2.0, 4.0)]
_OUT_OF_ROOM_A: Waypoints = [(2.0, 2.5), (5.0, 2.5), (7.0, 2.5)]  # through room A's door into the corridor
_INTO_ROOM_B: Waypoints = [
    (14.5, 2.5),
    (14.5, 4.5),
    (14.5, 7.5),
    (13.0, 7.5),
    (13.0, 5.0),
]  # corridor -> room B
_BACK_TO_ROOM_A: Waypoints = [(10.0, 2.0), (7.0, 2.5), (5.0, 2.5), (2.0, 2.5)]  # corridor -> room A

#: The walks of :func:`~vision_submaps.synthetic.streams.make_stream`: floor plan, waypoints and speed (m/s).
CASES: dict[str, dict[str, Any]] = {
    "room_corridor": {
        "plan": office_plan,
        "waypoints": [
            (1.2, 1.2),
            (4.5, 1.2),
            (4.5, 4.0),
            (1.5, 4.0),
            (1.5, 2.5),
            (5.0, 2.5),
            (7.0, 2.5),
            (15.0, 2.5),
        ],
        "speed": 0.7,
    },
    "room_corridor_room": {
        "plan": office_plan,
        "waypoints": [(1.0, 1.0), (4.8, 1.0), (4.8, 4.2), (2.0, 4.2), *_OUT_OF_ROOM_A, *_INTO_ROOM_B],
        "speed": 0.8,
    },
    "room_corridor_room_alt": {
        "plan": office_plan,
        "waypoints": [
            (3.0, 4.3),
            (1.0, 4.3),
            (1.0, 0.8),
            (3.5, 0.8),
            (3.5, 3.3),
            (5.2, 2.6),
            (7.0, 2.4),
            (11.0, 2.0),
            (14.3, 2.2),
            (14.6, 4.5),
            (16.0, 6.0),
            (16.0, 8.0),
        ],
        "speed": 0.55,
    },
    "loop": {
        "plan": office_plan,
        "waypoints": [
            *_ROUND_ROOM_A,
            *_OUT_OF_ROOM_A,
            (16.5, 2.5),
            (16.5, 2.0),
            *_BACK_TO_ROOM_A,
            (1.2, 1.2),
        ],
        "speed": 0.75,
    },
    "single_room": {
        "plan": hall_plan,
        "waypoints": [
            (1.0, 1.0),
            (7.0, 1.0),
            (7.0, 5.0),
            (1.0, 5.0),
            (1.0, 2.0),
            (6.0, 3.0),
            (2.0, 4.5),
            (4.0, 1.2),
        ],
        "speed": 0.8,
    },
}

#: One lap of the "long" case in the office world (repeated as often as its length needs).
LONG_LAP: Waypoints = [
    *_ROUND_ROOM_A,
    *_OUT_OF_ROOM_A,
    *_INTO_ROOM_B,
    (14.5, 4.5),
    (14.5, 2.5),
    (17.0, 2.0),
    *_BACK_TO_ROOM_A,
]
#: Walking speed of the "long" case when none is given, m/s.
LONG_SPEED_MPS = 0.75
