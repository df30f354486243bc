"""The settings of the evaluation: the matching tolerances of area changes, landmarks and relative poses.

One small module of its own, so that every scoring module can take it without importing the others.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EvaluationConfig:
    """How detections are scored."""

    tolerance_m: float = 1.0  # a detection within this travel distance (metres, along the true path) matches
    tolerance_frames: int | None = None  # used instead of metres when set, or when no true poses exist
    landmark_match_radius_m: float = (
        0.35  # an estimated landmark takes the area of the nearest true one within this
    )
    rpe_delta_frames: int = 10  # frame offset of the relative pose error
