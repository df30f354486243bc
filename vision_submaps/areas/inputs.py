"""The per-frame input of the area stage: one record that every area detector's ``update`` takes.

The detectors (:class:`vision_submaps.areas.detector.AreaDetector` and the baselines of
:mod:`vision_submaps.areas.baselines`) all read the same frame data; holding it in one record keeps their
signatures identical and lets callers build it once. The record stores what the caller passed, unconverted:
each detector converts the arrays it reads itself.
"""

from __future__ import annotations

from dataclasses import dataclass

from numpy.typing import ArrayLike


@dataclass(frozen=True)
class AreaInput:
    """One frame of input for new-area detection.

    Attributes:
        frame: frame index (increasing).
        matched_ids: (m,) int64 ids of the landmarks matched in this frame.
        map_ids: (M,) int64 ids of the active map's landmarks (a superset is fine; graph nodes missing from
            it are dropped from the graph at the next partition).
        map_points_world: (M, 3) float64 their positions in the world frame, metres.
        cam_position_world: (3,) camera centre in the world frame, metres.
        removed_ids: optional (r,) int64 landmarks removed from the map since the previous frame.
        cam_down_world: optional (3,) the camera's image-down axis (y of the OpenCV camera frame) in the
            world frame. Its running mean estimates the vertical, and the geometric tests then work in
            the horizontal plane (areas are separated on the floor plan; a cut between landmarks high on
            the walls and low ones is no boundary). Without it the tests use the full 3D positions.
        free_width_m: optional free width of the way at the camera, across its direction of travel,
            metres (:class:`vision_submaps.areas.freespace.FreeSpace`; NaN: unknown). It gives the doorway
            test its evidence; while no finite width has been given, the detector uses the landmark
            boundary test alone.
        free_width_lower_m: optional lower bound of the free width (:meth:`FreeSpaceMap.free_width_bounds
            <vision_submaps.areas.freespace.FreeSpaceMap.free_width_bounds>`): where ``free_width_m`` is inf
            because a side of the way ends in space never observed, the observed part; it counts as evidence
            of a wider way, never of a narrow one. None: ``free_width_m`` itself.
    """

    frame: int
    matched_ids: ArrayLike
    map_ids: ArrayLike
    map_points_world: ArrayLike
    cam_position_world: ArrayLike
    removed_ids: ArrayLike | None = None
    cam_down_world: ArrayLike | None = None
    free_width_m: float | None = None
    free_width_lower_m: float | None = None
