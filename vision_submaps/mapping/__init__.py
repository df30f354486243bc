"""EKF local map: stereo observation model, visual-odometry prior, data association, landmark ids."""

from .config import MapperConfig
from .ekf import StereoEkf, UpdateResult
from .mapper import LocalMapper
from .observation import observe, triangulate_stereo
from .odometry import OdometryConfig, OdometryResult
from .records import FrameTimes, LocalMapState, MapFrame, MapLandmarks

__all__ = [
    "FrameTimes",
    "LocalMapState",
    "LocalMapper",
    "MapFrame",
    "MapLandmarks",
    "MapperConfig",
    "OdometryConfig",
    "OdometryResult",
    "StereoEkf",
    "UpdateResult",
    "observe",
    "triangulate_stereo",
]
