"""Seeded covisibility streams for testing and benchmarking new-area detection (no images, no rendering).

A stream is what the area detector sees when data association is perfect: per frame, the ids of the landmarks
visible from the camera, their 3D world positions, and the camera centre, together with the ground truth
(the area holding the camera at every frame, the area of every landmark, and the transition frames).

World model (world frame z up, floor at z = 0, x/y are floor-plan coordinates in metres, like
``synthetic/world.py``): areas are axis-aligned boxes on the floor plan; doors are gaps in the wall two
touching boxes share. Landmarks lie on the inner faces of every box's walls (a face belongs to the box it
faces), at heights 0.3-2.2 m, a few centimetres inside the box. A landmark is visible from a camera when it
faces the camera, lies within the field of view (77° x 55°, camera looking horizontally along its heading)
and the range (0.3-8 m), and the floor-plan segment from the camera to it crosses no wall except through a
door gap; each visible landmark is then missed with probability ``miss_rate``. The floor plans and the
camera walks of the cases are in :mod:`vision_submaps.synthetic.stream_worlds`.

Everything is deterministic given the seed. Landmark ids are random, non-contiguous int64 values. Every
landmark also carries a synthetic descriptor (a random non-negative unit vector of 128 values, like
RootSIFT); :meth:`Stream.observe_descriptors` adds per-observation noise.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError
from vision_submaps.synthetic.stream_worlds import (
    CASES,
    LONG_LAP,
    LONG_SPEED_MPS,
    Area,
    Door,
    FloorPlan,
    hall_plan,
    office_plan,
)

__all__ = ["Area", "Door", "FloorPlan", "Stream", "cases", "hall_plan", "make_stream", "office_plan"]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

HFOV_DEG = 77.0  # horizontal field of view, degrees (EuRoC-like 752 px at f = 458 px)
VFOV_DEG = 55.0  # vertical field of view, degrees
RANGE_M = 8.0  # maximum landmark distance, metres
MIN_RANGE_M = 0.3  # minimum landmark distance, metres
CAMERA_HEIGHT_M = 1.3  # camera centre above the floor, metres
FPS = 20.0  # frames per second
DESCRIPTOR_DIM = 128  # descriptor length (RootSIFT)


@dataclass(frozen=True)
class Stream:
    """A covisibility stream with ground truth.

    Attributes:
        name: case name.
        plan: the floor plan.
        fps: frame rate, Hz.
        landmark_ids: (L,) int64, random distinct ids.
        landmark_points: (L, 3) float64, world positions, metres.
        landmark_area: (L,) int64, index into ``plan.areas`` of the area whose wall holds the landmark.
        landmark_descriptors: (L, 128) float32, unit-norm, non-negative.
        cam_positions: (F, 3) float64, camera centre per frame, world frame, metres.
        cam_yaw: (F,) float64, heading (angle of the optical axis from +x, counter-clockwise), radians.
        frame_area: (F,) int64, area holding the camera centre (the previous one while in a door gap).
        visible: F arrays (m_f,) int64, ids of the landmarks matched in each frame.
        transitions: tuple of (frame, from_area, to_area): first frame whose camera centre is inside the new
            area's box.
        travelled_m: (F,) float64, distance travelled by the camera up to each frame, metres.
        seed: the generator seed.
    """

    name: str
    plan: FloorPlan
    fps: float
    landmark_ids: NDArray[np.int64]
    landmark_points: Array
    landmark_area: NDArray[np.int64]
    landmark_descriptors: NDArray[np.float32]
    cam_positions: Array
    cam_yaw: Array
    frame_area: NDArray[np.int64]
    visible: tuple[NDArray[np.int64], ...]
    transitions: tuple[tuple[int, int, int], ...]
    travelled_m: Array
    seed: int

    def __len__(self) -> int:
        return int(self.cam_positions.shape[0])

    def index_of(self, ids: NDArray[np.int64]) -> NDArray[np.intp]:
        """Row of each landmark id in the ``landmark_*`` arrays."""
        order = np.argsort(self.landmark_ids)
        pos = np.searchsorted(self.landmark_ids[order], ids)
        return order[pos]

    def T_world_cam(self, frame: int) -> Array:
        """(4, 4) pose of the camera (OpenCV axes: z along the heading, y down) in the world frame."""
        yaw = float(self.cam_yaw[frame])
        z = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        y = np.array([0.0, 0.0, -1.0])
        x = np.cross(y, z)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, z])
        T[:3, 3] = self.cam_positions[frame]
        return T

    def frame_inputs(self, frame: int) -> dict[str, Any]:
        """Keyword arguments of one frame's ``vision_submaps.areas.inputs.AreaInput`` (positions of every landmark)."""
        return {
            "frame": frame,
            "matched_ids": self.visible[frame],
            "map_ids": self.landmark_ids,
            "map_points_world": self.landmark_points,
            "cam_position_world": self.cam_positions[frame],
        }

    def range_scan(
        self, frame: int, fov_deg: float = 77.3, n_rays: int = 160, max_range_m: float = 8.0
    ) -> Array:
        """Exact virtual range scan of one frame (the input of :class:`vision_submaps.areas.freespace.FreeSpace`).

        Rays at camera height across the horizontal field of view hit the floor plan's wall faces (door gaps
        open); rays that hit nothing within ``max_range_m`` are left out.

        Returns:
            (M, 3) float64 hit points in the camera frame (OpenCV axes, y = 0), metres, left to right.
        """
        segs = _wall_segments(self.plan)
        a = np.array([q0 for _, q0, _, _ in segs])
        b = np.array([q1 for _, _, q1, _ in segs])
        c = self.cam_positions[frame, :2]
        yaw = float(self.cam_yaw[frame])
        half = math.radians(0.5 * fov_deg)
        ang = yaw + np.linspace(half, -half, n_rays)  # left of the image first (counter-clockwise is left)
        r = np.stack([np.cos(ang), np.sin(ang)], axis=1) * max_range_m  # (n, 2)
        t, u, ok = _ray_segment_params(c, r, a, b)
        hit = ok & (t > 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
        t = np.where(hit, t, np.inf).min(axis=1)
        keep = np.isfinite(t)
        pts_world = c + r[keep] * t[keep, None]
        T = self.T_world_cam(frame)
        P = np.column_stack([pts_world, np.full(int(keep.sum()), self.cam_positions[frame, 2])])
        return (P - T[:3, 3]) @ T[:3, :3]

    def observe_descriptors(
        self, frame: int, ids: NDArray[np.int64], noise: float = 0.05
    ) -> NDArray[np.float32]:
        """Descriptors of landmarks as observed in one frame: base descriptor + Gaussian noise, renormalised.

        Args:
            frame: frame index (seeds the noise, so the same call gives the same result).
            ids: (m,) int64 landmark ids.
            noise: standard deviation of the noise per component relative to the unit-norm descriptor length.
        """
        rng = np.random.default_rng([self.seed, 7919, int(frame)])
        base = self.landmark_descriptors[self.index_of(np.asarray(ids, dtype=np.int64))].astype(np.float64)
        d = np.abs(base + rng.normal(0.0, noise / math.sqrt(DESCRIPTOR_DIM), base.shape))
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return d.astype(np.float32)


# ---------------------------------------------------------------------------------------------- geometry


def _wall_segments(plan: FloorPlan) -> list[tuple[int, Array, Array, Array]]:
    """Wall faces (area index, start (2,), end (2,), inward normal (2,)) with the door gaps removed."""
    out: list[tuple[int, Array, Array, Array]] = []
    for k, a in enumerate(plan.areas):
        sides = [
            (np.array([a.x_min, a.y_min]), np.array([a.x_max, a.y_min]), np.array([0.0, 1.0])),
            (np.array([a.x_max, a.y_min]), np.array([a.x_max, a.y_max]), np.array([-1.0, 0.0])),
            (np.array([a.x_max, a.y_max]), np.array([a.x_min, a.y_max]), np.array([0.0, -1.0])),
            (np.array([a.x_min, a.y_max]), np.array([a.x_min, a.y_min]), np.array([1.0, 0.0])),
        ]
        for p0, p1, nrm in sides:
            vertical = abs(p0[0] - p1[0]) < 1e-9
            axis = 1 if vertical else 0
            lo, hi = sorted((float(p0[axis]), float(p1[axis])))
            pieces = [(lo, hi)]
            for d in plan.doors:
                if d.vertical != vertical:
                    continue
                line = d.x if vertical else d.y
                if abs(line - p0[1 - axis]) > 1e-9:
                    continue
                c = d.y if vertical else d.x
                g0, g1 = c - 0.5 * d.width_m, c + 0.5 * d.width_m
                nxt = []
                for s0, s1 in pieces:
                    if g1 <= s0 or g0 >= s1:
                        nxt.append((s0, s1))
                        continue
                    if g0 > s0:
                        nxt.append((s0, g0))
                    if g1 < s1:
                        nxt.append((g1, s1))
                pieces = nxt
            for s0, s1 in pieces:
                if s1 - s0 < 1e-6:
                    continue
                q0, q1 = p0.copy(), p0.copy()
                q0[axis], q1[axis] = s0, s1
                out.append((k, q0, q1, nrm))
    return out


def _ray_segment_params(
    origin: Array, r: Array, seg_a: Array, seg_b: Array
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Where rays ``origin + t r_i`` meet the lines of segments ``a_j + u (b_j - a_j)``: ``(t, u, ok)``, (n, m).

    ``ok`` is False for parallel pairs (their ``t``, ``u`` are not finite).
    """
    s = seg_b - seg_a  # (m, 2)
    qp = seg_a - origin  # (m, 2)
    denom = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]  # (n, m)
    t_num = qp[None, :, 0] * s[None, :, 1] - qp[None, :, 1] * s[None, :, 0]
    u_num = qp[None, :, 0] * r[:, None, 1] - qp[None, :, 1] * r[:, None, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return t_num / denom, u_num / denom, np.abs(denom) > 1e-9


def _segments_block(cam_xy: Array, pts_xy: Array, seg_a: Array, seg_b: Array) -> NDArray[np.bool_]:
    """(n,) whether the segment cam -> pts[i] properly crosses any wall segment (a_j, b_j)."""
    if pts_xy.shape[0] == 0 or seg_a.shape[0] == 0:
        return np.zeros(pts_xy.shape[0], dtype=bool)
    t, u, ok = _ray_segment_params(cam_xy, pts_xy - cam_xy, seg_a, seg_b)
    eps = 1e-9
    hit = ok & (t > eps) & (t < 1.0 - eps) & (u >= -eps) & (u <= 1.0 + eps)
    return np.any(hit, axis=1)


def _sample_landmarks(
    plan: FloorPlan, density_per_m: float, rng: np.random.Generator
) -> tuple[Array, NDArray[np.int64], Array]:
    """Landmarks on wall faces: points (L, 3), area index (L,), inward floor-plan normal (L, 2)."""
    pts, area, normals = [], [], []
    for k, a, b, nrm in _wall_segments(plan):
        length = float(np.linalg.norm(b - a))
        n = int(rng.poisson(density_per_m * length))
        if n == 0:
            continue
        t = rng.uniform(0.0, 1.0, n)
        xy = a[None, :] + t[:, None] * (b - a)[None, :] + 0.03 * nrm[None, :]
        z = rng.uniform(0.3, 2.2, n)
        pts.append(np.column_stack([xy, z]))
        area.append(np.full(n, k, dtype=np.int64))
        normals.append(np.repeat(nrm[None, :], n, axis=0))
    return np.concatenate(pts), np.concatenate(area), np.concatenate(normals)


def _walk(
    waypoints: list[tuple[float, float]], speed_mps: float, fps: float, lookahead_m: float, pause_s: float
) -> tuple[Array, Array, Array]:
    """Positions (F, 2), headings (F,) and travelled distance (F,) of a constant-speed walk."""
    wp = np.asarray(waypoints, dtype=np.float64)
    seg = np.diff(wp, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = float(cum[-1])
    step = speed_mps / fps
    n_walk = int(math.floor(total / step)) + 1
    s = np.concatenate([np.full(int(round(pause_s * fps)), 0.0), np.arange(n_walk) * step])

    def at(si: Array) -> Array:
        si = np.clip(si, 0.0, total)
        k = np.clip(np.searchsorted(cum, si, side="right") - 1, 0, len(seg) - 1)
        f = (si - cum[k]) / np.maximum(seg_len[k], 1e-12)
        return wp[k] + f[:, None] * seg[k]

    pos = at(s)
    ahead = at(s + lookahead_m) - at(s - 0.25 * lookahead_m)
    yaw = np.arctan2(ahead[:, 1], ahead[:, 0])
    return pos, np.unwrap(yaw), s


def cases() -> tuple[str, ...]:
    """Names accepted by :func:`make_stream`."""
    return (*CASES, "static", "long")


def make_stream(
    case: str,
    seed: int = 0,
    miss_rate: float = 0.1,
    density_per_m: float = 6.0,
    speed_mps: float | None = None,
    n_frames: int = 10_000,
) -> Stream:
    """Generate one covisibility stream.

    Args:
        case: one of :func:`cases`: "room_corridor", "room_corridor_room", "room_corridor_room_alt" (same world,
            another trajectory and speed), "loop" (out into the corridor and back into the first room),
            "single_room" (no transition), "static" (a camera standing still in the single room, 3 mm jitter),
            "long" (``n_frames`` frames going round the office world).
        seed: seed of landmarks, misses, descriptors and jitter.
        miss_rate: probability that a visible landmark is not matched in a frame.
        density_per_m: landmarks per metre of wall face.
        speed_mps: walking speed (0.5-1 m/s); None uses the case's own speed.
        n_frames: length of the "long" case.
    """
    if not 0.0 <= miss_rate < 1.0:
        raise ConfigError(f"miss_rate must be in [0, 1), got {miss_rate}")
    # One generator for everything, drawn in this order: jitter, landmarks, ids, descriptors, misses.
    rng = np.random.default_rng(seed)
    plan, pos2, yaw, travelled = _camera_walk(case, speed_mps, n_frames, rng)
    points, area, normals = _sample_landmarks(plan, density_per_m, rng)
    ids, desc = _landmark_ids_and_descriptors(points.shape[0], rng)
    cam = np.column_stack([pos2, np.full(pos2.shape[0], CAMERA_HEIGHT_M)])
    visible = _matched_ids(plan, points, normals, ids, cam, yaw, miss_rate, rng)
    frame_area, transitions = _frame_areas(plan, pos2)
    logger.debug(
        "stream %s: %d frames, %d landmarks, %d transitions", case, len(cam), len(ids), len(transitions)
    )
    return Stream(
        name=case,
        plan=plan,
        fps=FPS,
        landmark_ids=ids,
        landmark_points=points,
        landmark_area=area,
        landmark_descriptors=desc,
        cam_positions=cam,
        cam_yaw=yaw,
        frame_area=frame_area,
        visible=tuple(visible),
        transitions=tuple(transitions),
        travelled_m=travelled - travelled[0],
        seed=seed,
    )


def _camera_walk(
    case: str, speed_mps: float | None, n_frames: int, rng: np.random.Generator
) -> tuple[FloorPlan, Array, Array, Array]:
    """The case's floor plan and camera walk: positions (F, 2), headings (F,), travelled distance (F,)."""
    if case == "static":
        n = 400
        pos2 = np.array([2.0, 3.0]) + rng.normal(0.0, 0.003, (n, 2))
        yaw = np.full(n, 0.2) + rng.normal(0.0, 0.002, n)
        travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos2, axis=0), axis=1))])
        return hall_plan(), pos2, yaw, travelled
    if case == "long":
        speed = speed_mps or LONG_SPEED_MPS
        loop_len = float(np.sum(np.linalg.norm(np.diff(np.asarray(LONG_LAP), axis=0), axis=1)))
        reps = int(math.ceil(n_frames * speed / FPS / loop_len)) + 1
        pos2, yaw, travelled = _walk(LONG_LAP * reps, speed, FPS, 0.6, 0.0)
        return office_plan(), pos2[:n_frames], yaw[:n_frames], travelled[:n_frames]
    if case in CASES:
        spec = CASES[case]
        plan = spec["plan"]()
        speed = speed_mps or float(spec["speed"])
        if not 0.5 <= speed <= 1.0:
            raise ConfigError(f"speed_mps must be within 0.5-1 m/s, got {speed}")
        return (plan, *_walk(spec["waypoints"], speed, FPS, 0.6, 0.5))
    raise ConfigError(f"unknown stream case {case!r}; expected one of {', '.join(cases())}")


def _landmark_ids_and_descriptors(
    n: int, rng: np.random.Generator
) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
    """Random distinct int64 ids (n,) in random order, and unit non-negative descriptors (n, 128)."""
    ids = np.sort(rng.choice(np.int64(1) << 40, size=n, replace=False).astype(np.int64))
    ids = rng.permutation(ids)
    desc = np.abs(rng.normal(size=(n, DESCRIPTOR_DIM)))
    return ids, (desc / np.linalg.norm(desc, axis=1, keepdims=True)).astype(np.float32)


def _matched_ids(
    plan: FloorPlan,
    points: Array,
    normals: Array,
    ids: NDArray[np.int64],
    cam: Array,
    yaw: Array,
    miss_rate: float,
    rng: np.random.Generator,
) -> list[NDArray[np.int64]]:
    """Per frame, the ids of the landmarks the camera sees (wall-occluded ones out) less the random misses."""
    segs = _wall_segments(plan)
    seg_a = np.array([s[1] for s in segs])
    seg_b = np.array([s[2] for s in segs])
    visible: list[NDArray[np.int64]] = []
    for f in range(cam.shape[0]):
        cand = _in_view(points, normals, cam[f], float(yaw[f]))
        blocked = _segments_block(cam[f, :2], points[cand, :2], seg_a, seg_b)
        cand = cand[~blocked]
        cand = cand[rng.random(cand.size) >= miss_rate]
        visible.append(ids[cand])
    return visible


def _in_view(points: Array, normals: Array, cam: Array, yaw: float) -> NDArray[np.intp]:
    """Indices of the landmarks facing a camera at ``cam`` (3,) with heading ``yaw``, in its field of view and
    range (walls not considered)."""
    half_h = math.radians(HFOV_DEG / 2.0)
    half_v = math.radians(VFOV_DEG / 2.0)
    d = points - cam
    dxy = d[:, :2]
    horiz = np.linalg.norm(dxy, axis=1)
    dist = np.linalg.norm(d, axis=1)
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    fwd = dxy @ heading
    ang = np.abs(np.arctan2(dxy[:, 0] * heading[1] - dxy[:, 1] * heading[0], fwd))
    elev = np.abs(np.arctan2(d[:, 2], np.maximum(fwd, 1e-9)))
    facing = np.sum(normals * (-dxy), axis=1) > 0.0
    return np.flatnonzero(
        (dist <= RANGE_M)
        & (dist >= MIN_RANGE_M)
        & (fwd > 0)
        & (ang <= half_h)
        & (elev <= half_v)
        & facing
        & (horiz > 1e-6)
    )


def _frame_areas(plan: FloorPlan, pos2: Array) -> tuple[NDArray[np.int64], list[tuple[int, int, int]]]:
    """Area of each frame's camera (the previous one while in a door gap) and the (frame, from, to) transitions."""
    frame_area = np.zeros(pos2.shape[0], dtype=np.int64)
    current = -1
    transitions: list[tuple[int, int, int]] = []
    for f in range(pos2.shape[0]):
        inside = [k for k, a in enumerate(plan.areas) if a.contains(pos2[f])[0]]
        if inside and inside[0] != current:
            if current >= 0:
                transitions.append((f, current, inside[0]))
            current = inside[0]
        frame_area[f] = max(current, 0)
    return frame_area, transitions
