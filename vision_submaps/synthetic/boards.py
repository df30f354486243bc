"""Rendered calibration boards seen by a stereo rig with known intrinsics, distortion and extrinsics.

Rendering is exact by construction: for every (supersampled) raw pixel the ray is found by undistorting the
pixel with the true camera model (``cv2.undistortPoints``, iterated to convergence), intersected with the board
plane, and the printed board texture is looked up there (``cv2.remap``). The supersamples of a pixel are
averaged (area sampling), so a board corner appears exactly where the true model projects it. The images are
RAW (distorted, unrectified), as a real rig delivers them, with mild blur and noise.

Frames: ``T_left_board`` maps board-frame points (metres, z = 0 on the board) into the left camera frame; the
right camera sees ``p_right = R p_left + T`` with the rig's ``R_right_left``/``t_right_left_m``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration.solve import BoardSpec, CharucoSpec, ChessboardSpec
from vision_submaps.camera.rig import StereoRig, write_rig
from vision_submaps.core.errors import ConfigError, OutputError
from vision_submaps.core.geometry import se3, so3_exp

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
# For the per-pixel rays: converged to 1e-9 px in well under 50 iterations for realistic lenses.
_RAY_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-9)


@dataclass(frozen=True)
class BoardRenderConfig:
    """How the board views are drawn (poses, image effects)."""

    n_pairs: int = 14  # number of stereo pairs
    supersample: int = 3  # samples per pixel side (area sampling of the texture)
    min_width_fraction: float = 0.3  # smallest board width over the image width (sets the distance)
    max_width_fraction: float = 0.7  # largest board width over the image width
    max_tilt_deg: float = 45.0  # largest angle between the board normal and the viewing direction, degrees
    max_roll_deg: float = 20.0  # largest in-plane rotation of the board, degrees
    min_spacing_px: float = 10.0  # smallest distance between neighbour corners in a view, pixels
    min_marker_px: float = (
        14.0  # ChArUco: smallest marker side in a view (2 px per bit of a 5x5 code), pixels
    )
    partial_fraction: float = 0.0  # fraction of the views with the board partly out of the left image
    blur_sigma_px: float = 0.5  # Gaussian blur of the final image (lens/defocus), pixels; 0 = none
    noise_sigma: float = 1.5  # Gaussian image noise, grey levels (of 255)
    seed: int = 0  # random seed of poses, lighting and noise

    def __post_init__(self) -> None:
        if self.n_pairs < 1:
            raise ConfigError(f"n_pairs must be >= 1, got {self.n_pairs}")
        if not 1 <= self.supersample <= 8:
            raise ConfigError(f"supersample must be in 1..8, got {self.supersample}")
        if not 0 < self.min_width_fraction <= self.max_width_fraction:
            raise ConfigError("need 0 < min_width_fraction <= max_width_fraction")
        if not 0 <= self.max_tilt_deg < 80:
            raise ConfigError(f"max_tilt_deg must be in [0, 80), got {self.max_tilt_deg}")
        if not 0 <= self.partial_fraction <= 1:
            raise ConfigError(f"partial_fraction must be in [0, 1], got {self.partial_fraction}")


@dataclass(frozen=True)
class RenderedBoardPair:
    """One rendered stereo view of the board.

    Attributes:
        name: the view's name (``01``, ``02``, ...).
        left: (H, W) uint8 raw left image.
        right: (H, W) uint8 raw right image.
        T_left_board: (4, 4) pose of the board in the left camera frame (metres).
        corners_left_px: (N, 2) float64 true projections of the board corners (indexed by corner id) into the
            raw left image, pixels; NaN where the corner is outside the image or behind the camera.
        corners_right_px: (N, 2) the same for the right image.
        partial: the view was drawn with the board partly out of the left image.
    """

    name: str
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    T_left_board: Array
    corners_left_px: Array
    corners_right_px: Array
    partial: bool


@dataclass(frozen=True)
class BoardSet:
    """Rendered calibration pairs and their ground truth.

    Attributes:
        board: the target.
        rig: the true rig (intrinsics, distortion, extrinsics).
        pairs: the rendered views.
    """

    board: BoardSpec
    rig: StereoRig
    pairs: tuple[RenderedBoardPair, ...]


def board_test_rig(width: int = 640, height: int = 480) -> StereoRig:
    """A realistic raw stereo rig for board rendering: barrel distortion, 12 cm baseline, slight misalignment.

    Focal length about 0.8 image widths (a 64° horizontal field of view); the distortion moves the image
    corners by about 8 % of the half-diagonal; the cameras differ a little in intrinsics and distortion.
    """
    s = width / 640.0
    K1 = np.array([[520.0 * s, 0.0, 322.5 * s], [0.0, 517.0 * s, 236.8 * s], [0.0, 0.0, 1.0]])
    K2 = np.array([[514.0 * s, 0.0, 316.2 * s], [0.0, 513.0 * s, 243.1 * s], [0.0, 0.0, 1.0]])
    D1 = np.array([-0.27, 0.085, 6e-4, -4e-4, -0.012])
    D2 = np.array([-0.25, 0.070, -3e-4, 5e-4, -0.008])
    R = so3_exp(np.radians([0.6, -1.2, 0.4]))
    T = np.array([-0.12, 0.0015, -0.001])
    return StereoRig(K1, D1, K2, D2, R, T, (width, height), source="board_test_rig")


_RAY_CACHE: dict[
    tuple[bytes, bytes, tuple[int, int], int], tuple[NDArray[np.float32], NDArray[np.float32]]
] = {}
_RAY_CACHE_SIZE = 4


def _pixel_rays(
    K: Array, dist: Array, size: tuple[int, int], supersample: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Normalised undistorted coordinates (x, y), each (H*s, W*s), of the supersample points of every raw pixel.

    Pixel (u, v) covers [u - 0.5, u + 0.5] x [v - 0.5, v + 0.5] (pixel centres at integers, as in OpenCV); its
    s x s samples sit at the centres of an s x s split of that square. The undistortion is iterated until the
    re-distorted point is within 1e-9 px of the sample. float32 keeps 1e-4 px over the image, far below the
    detector noise. Results are cached per camera (several board sets are usually drawn with one rig).
    """
    key = (
        np.asarray(K, np.float64).tobytes(),
        np.asarray(dist, np.float64).tobytes(),
        (int(size[0]), int(size[1])),
        supersample,
    )
    if key in _RAY_CACHE:
        return _RAY_CACHE[key]
    w, h = size
    s = supersample
    offs = (np.arange(s) + 0.5) / s - 0.5
    xs = (np.arange(w)[:, None] + offs[None, :]).ravel()
    ys = (np.arange(h)[:, None] + offs[None, :]).ravel()
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1).reshape(-1, 1, 2)
    und = np.asarray(cv2.undistortPoints(pts, K, dist, criteria=_RAY_CRITERIA), dtype=np.float64).reshape(
        h * s, w * s, 2
    )
    rays = (
        np.ascontiguousarray(und[..., 0], dtype=np.float32),
        np.ascontiguousarray(und[..., 1], dtype=np.float32),
    )
    if len(_RAY_CACHE) >= _RAY_CACHE_SIZE:
        _RAY_CACHE.pop(next(iter(_RAY_CACHE)))
    _RAY_CACHE[key] = rays
    return rays


_RADIUS_CACHE: dict[tuple[bytes, bytes, tuple[int, int]], float] = {}


def _max_valid_radius(K: Array, dist: Array, size: tuple[int, int]) -> float:
    """Normalised radius of the farthest image border point: beyond it the distortion polynomial may fold."""
    key = (
        np.asarray(K, np.float64).tobytes(),
        np.asarray(dist, np.float64).tobytes(),
        (int(size[0]), int(size[1])),
    )
    if key not in _RADIUS_CACHE:
        _RADIUS_CACHE[key] = _compute_max_valid_radius(K, dist, size)
    return _RADIUS_CACHE[key]


def _compute_max_valid_radius(K: Array, dist: Array, size: tuple[int, int]) -> float:
    w, h = size
    border = np.array(
        [[x, y] for x in np.linspace(-0.5, w - 0.5, 9) for y in (-0.5, h - 0.5)]
        + [[x, y] for y in np.linspace(-0.5, h - 0.5, 9) for x in (-0.5, w - 0.5)],
        dtype=np.float64,
    )
    und = cv2.undistortPoints(border.reshape(-1, 1, 2), K, dist, criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
    return float(np.max(np.linalg.norm(und, axis=1))) * 1.02


def project_board(T_cam_board: Array, points_b: Array, K: Array, dist: Array, size: tuple[int, int]) -> Array:
    """True projections of board points into a raw image; NaN when outside the image or behind the camera.

    Args:
        T_cam_board: (4, 4) board pose in the camera frame.
        points_b: (N, 3) board-frame points, metres.
        K: (3, 3) camera matrix.
        dist: (k,) distortion coefficients.
        size: (width, height), pixels.

    Returns:
        (N, 2) float64 pixel coordinates.
    """
    p_cam = points_b @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    uv, _ = cv2.projectPoints(points_b, cv2.Rodrigues(T_cam_board[:3, :3])[0], T_cam_board[:3, 3], K, dist)
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    w, h = size
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.linalg.norm(p_cam[:, :2] / p_cam[:, 2:3], axis=1)
    ok = (p_cam[:, 2] > 1e-6) & (r <= _max_valid_radius(K, dist, size))
    ok &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
    uv[~ok] = np.nan
    return uv


def _render_view(
    board: BoardSpec,
    T_cam_board: Array,
    rays: tuple[NDArray[np.float32], NDArray[np.float32]],
    K: Array,
    size: tuple[int, int],
    supersample: int,
    levels: tuple[float, float, float, float],
    cfg: BoardRenderConfig,
    rng: np.random.Generator,
) -> NDArray[np.uint8]:
    """Render one raw image of the board (see the module docstring for the method)."""
    w, h = size
    s = supersample
    depth = float(T_cam_board[2, 3])
    # Texture resolution near one texel per supersample (bilinear lookup then acts as a small area filter).
    square_px = K[0, 0] * board.square_m / max(depth, 1e-6) * s
    pps = int(np.clip(round(square_px), 24, 512))  # >= 24: ArUco markers need a few texels per bit
    tex_u8, origin = board.texture(pps)
    # Channel 0: the print (0 black .. 1 white); channel 1: ones. Sampled with a zero border, channel 1 is the
    # antialiased board coverage alpha and channel 0 the print premultiplied by it (remap is linear).
    tex = np.dstack([tex_u8.astype(np.float32) / 255.0, np.ones(tex_u8.shape, np.float32)])
    ppm = pps / board.square_m
    # Plane homography: camera ray (x, y, 1) ~ [r1 r2 t] (bx, by, 1); Hinv maps rays to board points.
    H = np.column_stack([T_cam_board[:3, 0], T_cam_board[:3, 1], T_cam_board[:3, 3]])
    ramp, wave = _background_fields(w, h)
    black, white, bg, grad = (np.float32(v) for v in levels)
    # The background is smooth: its value at the pixel centre equals its pixel mean to well below a grey level.
    img = bg * (1.0 + grad * ramp) + np.float32(6.0) * wave
    x0, y0, x1, y1 = _board_bbox(board, T_cam_board, tex_u8.shape, origin, ppm, K, rays, size)
    if x1 > x0 and y1 > y0:
        # float32 per-pixel arithmetic (the maps cv2.remap takes are float32 anyway).
        Hinv = np.linalg.inv(H).astype(np.float32)
        x = rays[0][y0 * s : y1 * s, x0 * s : x1 * s]
        y = rays[1][y0 * s : y1 * s, x0 * s : x1 * s]
        bw = Hinv[2, 0] * x + Hinv[2, 1] * y + Hinv[2, 2]
        behind = bw <= 1e-9
        # Texture sample coordinates; texel centres sit at integer + 0.5 in continuous texture coordinates.
        a = Hinv[:2] * np.float32(ppm)
        off = (origin - 0.5).astype(np.float32)
        map_x = (a[0, 0] * x + a[0, 1] * y + a[0, 2]) / bw + off[0]
        map_y = (a[1, 0] * x + a[1, 1] * y + a[1, 2]) / bw + off[1]
        if np.any(behind):
            map_x[behind] = -1e6
            map_y[behind] = -1e6
        sampled = cv2.remap(
            tex, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
        )
        print_premult, alpha = sampled[..., 0], sampled[..., 1]
        board_ss = black * alpha + (white - black) * print_premult
        # Area sampling: an integer-factor INTER_AREA resize is the exact mean of each s x s block.
        size_px = (x1 - x0, y1 - y0)
        board_px = cv2.resize(board_ss, size_px, interpolation=cv2.INTER_AREA) if s > 1 else board_ss
        alpha_px = cv2.resize(alpha, size_px, interpolation=cv2.INTER_AREA) if s > 1 else alpha
        region = img[y0:y1, x0:x1]
        img[y0:y1, x0:x1] = board_px + (1.0 - alpha_px) * region
    if cfg.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), cfg.blur_sigma_px)
    img = np.asarray(img, np.float32) + np.asarray(rng.normal(0.0, cfg.noise_sigma, img.shape), np.float32)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _board_bbox(
    board: BoardSpec,
    T_cam_board: Array,
    tex_shape: tuple[int, ...],
    origin: Array,
    ppm: float,
    K: Array,
    rays: tuple[NDArray[np.float32], NDArray[np.float32]],
    size: tuple[int, int],
) -> tuple[int, int, int, int]:
    """Pixel box (x0, y0, x1, y1), end exclusive, that holds the whole printed board in the raw image.

    Found from the rays of a coarse pixel grid (every 4th pixel, the image border included) that hit the
    print, grown by 6 pixels; the full image when the print covers the border grid points.
    """
    w, h = size
    s = rays[0].shape[1] // w
    step = 4
    ys = np.r_[np.arange(0, h, step), h - 1]
    xs = np.r_[np.arange(0, w, step), w - 1]
    x = rays[0][ys * s][:, xs * s].astype(np.float64)
    y = rays[1][ys * s][:, xs * s].astype(np.float64)
    H = np.column_stack([T_cam_board[:3, 0], T_cam_board[:3, 1], T_cam_board[:3, 3]])
    Hinv = np.linalg.inv(H)
    bw = Hinv[2, 0] * x + Hinv[2, 1] * y + Hinv[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (Hinv[0, 0] * x + Hinv[0, 1] * y + Hinv[0, 2]) / bw * ppm + origin[0]
        v = (Hinv[1, 0] * x + Hinv[1, 1] * y + Hinv[1, 2]) / bw * ppm + origin[1]
    hit = (bw > 0) & (u >= -1) & (v >= -1) & (u <= tex_shape[1] + 1) & (v <= tex_shape[0] + 1)
    if not hit.any():
        return 0, 0, 0, 0
    iy, ix = np.nonzero(hit)
    pad = step + 6
    return (
        max(int(xs[ix.min()]) - pad, 0),
        max(int(ys[iy.min()]) - pad, 0),
        min(int(xs[ix.max()]) + pad + 1, w),
        min(int(ys[iy.max()]) + pad + 1, h),
    )


_BG_CACHE: dict[tuple[int, int], tuple[NDArray[np.float32], NDArray[np.float32]]] = {}


def _background_fields(w: int, h: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """A horizontal ramp in [-0.5, 0.5] and a smooth wave in [-1, 1], (h, w) each: the background's shading."""
    if (w, h) not in _BG_CACHE:
        gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
        _BG_CACHE.clear()
        _BG_CACHE[(w, h)] = (gx / w - 0.5, np.sin(gy / h * 3.1 + gx / w * 1.7))
    return _BG_CACHE[(w, h)]


def _board_frame_extent(board: BoardSpec) -> tuple[Array, Array]:
    """Board centre (3,) and the 4 outer corners (4, 3) of the squares area, board frame, metres."""
    obj = board.object_points()
    lo = obj[:, :2].min(axis=0) - board.square_m
    hi = obj[:, :2].max(axis=0) + board.square_m
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
    outer = np.array(
        [[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]], dtype=np.float64
    )
    return centre, outer


def _neighbour_spacing(corners_px: Array, board: BoardSpec) -> float:
    """Smallest image distance between grid-neighbour corners (visible ones), pixels."""
    if isinstance(board, ChessboardSpec):
        nx, ny = board.cols, board.rows
    else:
        nx, ny = board.squares_x - 1, board.squares_y - 1
    grid = corners_px.reshape(ny, nx, 2)
    d = np.concatenate(
        [
            np.linalg.norm(np.diff(grid, axis=1), axis=2).ravel(),
            np.linalg.norm(np.diff(grid, axis=0), axis=2).ravel(),
        ]
    )
    d = d[np.isfinite(d)]
    return float(d.min()) if d.size else math.inf


def _random_pose(
    board: BoardSpec,
    rig: StereoRig,
    cfg: BoardRenderConfig,
    rng: np.random.Generator,
    aim: Array,
    frac: float,
) -> Array:
    """A board pose whose centre lies on the ray of image point ``aim`` (fractions of width, height)."""
    w, h = rig.image_size
    centre, outer = _board_frame_extent(board)
    board_w = float(np.linalg.norm(outer[1] - outer[0]))
    depth = rig.K_left[0, 0] * board_w / (frac * w)
    tilt = math.radians(cfg.max_tilt_deg) * math.sqrt(rng.uniform(0.05, 1.0))
    axis_angle = rng.uniform(0, 2 * math.pi)
    roll = math.radians(rng.uniform(-cfg.max_roll_deg, cfg.max_roll_deg))
    R = so3_exp(tilt * np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])) @ so3_exp(
        [0.0, 0.0, roll]
    )
    pix = np.array([aim[0] * w, aim[1] * h], dtype=np.float64)
    ray = cv2.undistortPoints(pix.reshape(1, 1, 2), rig.K_left, rig.dist_left, criteria=_UNDISTORT_CRITERIA)
    ray = np.append(np.asarray(ray, np.float64).ravel(), 1.0)
    return se3(R, depth * ray - R @ centre)


def _cells(points_px: Array, size: tuple[int, int], grid: tuple[int, int] = (16, 12)) -> set[tuple[int, int]]:
    """Cells of a fine grid over the image that hold at least one of the (finite) points."""
    w, h = size
    p = points_px[np.isfinite(points_px[:, 0])]
    cx = np.clip((p[:, 0] + 0.5) * grid[0] / w, 0, grid[0] - 1).astype(int)
    cy = np.clip((p[:, 1] + 0.5) * grid[1] / h, 0, grid[1] - 1).astype(int)
    return set(zip(cx.tolist(), cy.tolist(), strict=True))


def _coverage_gain(new_cells: set[tuple[int, int]], grid: tuple[int, int] = (16, 12)) -> float:
    """Score of newly covered cells: border cells count 3x (the distortion is largest and least constrained
    there, and a full board can never reach them)."""
    gx, gy = grid
    n_border = sum(1 for x, y in new_cells if x in (0, gx - 1) or y in (0, gy - 1))
    return float(len(new_cells) + 2 * n_border)


def _sample_pose(
    board: BoardSpec,
    rig: StereoRig,
    cfg: BoardRenderConfig,
    rng: np.random.Generator,
    partial: bool,
    covered: tuple[set[tuple[int, int]], set[tuple[int, int]]],
    n_candidates: int = 30,
) -> Array:
    """Pick a board pose T_left_board among random candidates, greedily maximising new corner coverage.

    Full views must show every square in both images (with a small margin) and keep neighbour corners at
    least ``cfg.min_spacing_px`` apart; partial views show 25-85 % of the corners in the left image. Among
    the valid candidates the one whose corners fall in most not-yet-covered cells of a 16x12 grid (left plus
    right image) wins, so that the corners cover the whole image after a few views, corners included.
    """
    w, h = rig.image_size
    _, outer = _board_frame_extent(board)
    T_rl = se3(rig.R_right_left, rig.t_right_left_m)
    obj = board.object_points()
    best: tuple[float, Array] | None = None
    n_valid = 0
    for _attempt in range(40 * n_candidates):
        if n_valid >= n_candidates:
            break
        frac = rng.uniform(cfg.min_width_fraction, cfg.max_width_fraction)
        if partial:
            # Half of the candidates straddle an image corner, half an edge: the greedy choice below then
            # picks the ones that put corners into the not-yet-covered border cells, image corners included.
            side = rng.integers(8)
            t, edge = rng.uniform(0.15, 0.85), rng.uniform(-0.05, 0.05)
            a, b = rng.uniform(0.0, 0.15, 2)
            aim = np.array(
                [
                    [edge, t],
                    [1 - edge, t],
                    [t, edge],
                    [t, 1 - edge],
                    [a, b],
                    [1 - a, b],
                    [a, 1 - b],
                    [1 - a, 1 - b],
                ][side]
            )
        else:
            aim = rng.uniform(0.05, 0.95, 2)
        T_lb = _random_pose(board, rig, cfg, rng, aim, frac)
        T_rb = T_rl @ T_lb
        # The board must face both cameras (its normal pointing away from them).
        if (T_lb[:3, 2] @ T_lb[:3, 3]) <= 0 or (T_rb[:3, 2] @ T_rb[:3, 3]) <= 0:
            continue
        cl = project_board(T_lb, obj, rig.K_left, rig.dist_left, rig.image_size)
        cr = project_board(T_rb, obj, rig.K_right, rig.dist_right, rig.image_size)
        vis_l, vis_r = np.isfinite(cl[:, 0]), np.isfinite(cr[:, 0])
        spacing = min(_neighbour_spacing(cl, board), _neighbour_spacing(cr, board))
        if spacing < cfg.min_spacing_px:
            continue
        if isinstance(board, CharucoSpec) and spacing * board.marker_m / board.square_m < cfg.min_marker_px:
            continue  # the markers' code bits would be too small to decode
        if partial:
            if not (0.25 <= vis_l.mean() <= 0.85 and vis_r.mean() >= 0.25):
                continue
        else:
            margin = 3.0
            ol = project_board(T_lb, outer, rig.K_left, rig.dist_left, rig.image_size)
            orr = project_board(T_rb, outer, rig.K_right, rig.dist_right, rig.image_size)
            inside = all(
                np.all(np.isfinite(o))
                and o[:, 0].min() >= margin
                and o[:, 0].max() <= w - 1 - margin
                and o[:, 1].min() >= margin
                and o[:, 1].max() <= h - 1 - margin
                for o in (ol, orr)
            )
            if not (inside and vis_l.all() and vis_r.all()):
                continue
        n_valid += 1
        gain = _coverage_gain(_cells(cl, rig.image_size) - covered[0]) + _coverage_gain(
            _cells(cr, rig.image_size) - covered[1]
        )
        score = gain + rng.uniform(0.0, 0.5)
        if best is None or score > best[0]:
            best = (score, T_lb)
    if best is None:
        raise ConfigError(
            f"could not place the board ({board.describe()}) {'partly' if partial else 'fully'} in both images "
            f"of a {w}x{h} rig; use a smaller board or a smaller min_width_fraction"
        )
    return best[1]


def render_pair(
    board: BoardSpec,
    rig: StereoRig,
    T_left_board: Array,
    config: BoardRenderConfig = BoardRenderConfig(),
    seed: int = 0,
    levels: tuple[float, float, float, float] | None = None,
) -> RenderedBoardPair:
    """Render one stereo view of the board at a given pose.

    Args:
        board: the target.
        rig: the true rig.
        T_left_board: (4, 4) board pose in the left camera frame, metres.
        config: image effects (supersampling, blur, noise); the pose settings are not used.
        seed: seed of the noise (and of the lighting when ``levels`` is None).
        levels: (black, white, background, background ramp) grey levels; random when None.
    """
    return _render_pair(
        board,
        rig,
        np.asarray(T_left_board, np.float64),
        config,
        np.random.default_rng(seed),
        "01",
        False,
        levels,
    )


def _render_pair(
    board: BoardSpec,
    rig: StereoRig,
    T_lb: Array,
    config: BoardRenderConfig,
    rng: np.random.Generator,
    name: str,
    partial: bool,
    levels: tuple[float, float, float, float] | None = None,
) -> RenderedBoardPair:
    s = config.supersample
    rays_l = _pixel_rays(rig.K_left, rig.dist_left, rig.image_size, s)
    rays_r = _pixel_rays(rig.K_right, rig.dist_right, rig.image_size, s)
    T_rb = se3(rig.R_right_left, rig.t_right_left_m) @ T_lb
    obj = board.object_points()
    if levels is None:
        levels = (rng.uniform(15, 45), rng.uniform(190, 235), rng.uniform(90, 150), rng.uniform(-0.3, 0.3))
        # The right camera sees a slightly different exposure.
        levels_r = (
            levels[0] * rng.uniform(0.9, 1.1),
            levels[1] * rng.uniform(0.95, 1.05),
            levels[2],
            levels[3],
        )
    else:
        levels_r = levels
    left = _render_view(board, T_lb, rays_l, rig.K_left, rig.image_size, s, levels, config, rng)
    right = _render_view(board, T_rb, rays_r, rig.K_right, rig.image_size, s, levels_r, config, rng)
    return RenderedBoardPair(
        name=name,
        left=left,
        right=right,
        T_left_board=T_lb,
        corners_left_px=project_board(T_lb, obj, rig.K_left, rig.dist_left, rig.image_size),
        corners_right_px=project_board(T_rb, obj, rig.K_right, rig.dist_right, rig.image_size),
        partial=partial,
    )


def render_board_set(
    board: BoardSpec, rig: StereoRig | None = None, config: BoardRenderConfig = BoardRenderConfig()
) -> BoardSet:
    """Render stereo views of a calibration board with exact ground truth.

    Args:
        board: the target (chessboard or ChArUco).
        rig: the true rig; default :func:`board_test_rig` (640x480).
        config: poses and image effects.

    Returns:
        The rendered pairs with the true corner projections and board poses.

    Raises:
        ConfigError: the rig's lenses are not radial-tangential (the renderer projects with that model).
    """
    rig = board_test_rig() if rig is None else rig
    if rig.distortion_model != "radtan":
        raise ConfigError(
            f"board rendering models radial-tangential lenses; the rig ({rig.source}) has "
            f"{rig.distortion_model} ones"
        )
    rng = np.random.default_rng(config.seed)
    n_partial = int(round(config.partial_fraction * config.n_pairs))
    # Spread the partial views over the sequence instead of bunching them at the end.
    partial_idx = (
        set(np.linspace(0, config.n_pairs - 1, n_partial + 2)[1:-1].round().astype(int))
        if n_partial
        else set()
    )
    pairs = []
    covered: tuple[set[tuple[int, int]], set[tuple[int, int]]] = (set(), set())
    for k in range(config.n_pairs):
        partial = k in partial_idx
        T_lb = _sample_pose(board, rig, config, rng, partial, covered)
        pairs.append(_render_pair(board, rig, T_lb, config, rng, f"{k + 1:02d}", partial))
        covered[0].update(_cells(pairs[-1].corners_left_px, rig.image_size))
        covered[1].update(_cells(pairs[-1].corners_right_px, rig.image_size))
        logger.debug("rendered board view %d/%d (partial=%s)", k + 1, config.n_pairs, partial)
    return BoardSet(board=board, rig=rig, pairs=tuple(pairs))


def write_board_set(board_set: BoardSet, out_dir: str | Path, overwrite: bool = False) -> list[Path]:
    """Write the pairs as ``leftNN.png``/``rightNN.png``, the true rig as ``truth.yaml`` and the true corners.

    ``truth_corners.npz`` holds ``left_NN``/``right_NN`` arrays (N, 2) of true corner projections (NaN = not
    visible) and ``T_left_board_NN`` (4, 4) board poses.

    Raises:
        OutputError: the folder already holds board images and ``overwrite`` is false.
    """
    out = Path(out_dir)
    if out.exists() and any(out.glob("left*.png")) and not overwrite:
        raise OutputError(out, "already holds board images (use --overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    arrays: dict[str, Array] = {}
    for p in board_set.pairs:
        for side, img in (("left", p.left), ("right", p.right)):
            path = out / f"{side}{p.name}.png"
            if not cv2.imwrite(str(path), img):
                raise OutputError(path, "cannot write the image")
            written.append(path)
        arrays[f"left_{p.name}"] = p.corners_left_px
        arrays[f"right_{p.name}"] = p.corners_right_px
        arrays[f"T_left_board_{p.name}"] = p.T_left_board
    written.append(write_rig(out / "truth.yaml", board_set.rig))
    np.savez_compressed(out / "truth_corners.npz", **arrays)  # type: ignore[arg-type]
    written.append(out / "truth_corners.npz")
    return written
