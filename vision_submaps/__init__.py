"""vision_submaps: stereo region landmarks, EKF-SLAM and spectral new-area detection for hybrid maps.

The pipeline runs one way: frames → region landmarks → stereo → EKF local map → covisibility graph → area
detector → local maps and the topological map. The public API is re-exported here.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from vision_submaps.camera import StereoRig, read_rig, write_rig
from vision_submaps.core.errors import (
    CalibrationError,
    ConfigError,
    InputError,
    OutputError,
    SequenceError,
    VisionSubmapsError,
)
from vision_submaps.core.types import StereoLandmarks
from vision_submaps.datasets import Sequence, StereoFrame, open_sequence

try:
    __version__ = version("vision-submaps")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = [
    "CalibrationError",
    "ConfigError",
    "InputError",
    "OutputError",
    "Sequence",
    "SequenceError",
    "StereoFrame",
    "StereoLandmarks",
    "StereoRig",
    "VisionSubmapsError",
    "__version__",
    "open_sequence",
    "read_rig",
    "write_rig",
]
