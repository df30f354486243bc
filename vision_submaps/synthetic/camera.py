"""The simulated stereo camera of the synthetic worlds and how it is carried along a trajectory.

:class:`CameraConfig` is the rectified stereo camera (image size, focal length, baseline, rate) and its
carriage (height, tilt, walking wobble); :func:`camera_poses` walks it along a :class:`Trajectory`'s
smoothed path, and :func:`check_clearance` refuses a walk that comes too close to walls, ceilings or door
tops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vision_submaps.core.errors import ConfigError

from .world import Trajectory, World, obstacle_distance

Array = NDArray[np.float64]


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
