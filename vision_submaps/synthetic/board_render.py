"""Exact rendering of one raw image of a calibration board, and the true projections of its points.

Rendering is exact by construction: for every (supersampled) raw pixel the ray is found by undistorting the
pixel with the true camera model (``cv2.undistortPoints``, iterated to convergence), intersected with the board
plane, and the printed board texture is looked up there (``cv2.remap``). The supersamples of a pixel are
averaged (area sampling), so a board corner appears exactly where the true model projects it. The images are
RAW (distorted, unrectified), as a real rig delivers them, with mild blur and noise.

Frames: ``T_cam_board`` maps board-frame points (metres, z = 0 on the board) into the camera frame.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration.boards import BoardSpec

Array = NDArray[np.float64]

UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
# For the per-pixel rays: converged to 1e-9 px in well under 50 iterations for realistic lenses.
_RAY_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-9)


_RAY_CACHE: dict[
    tuple[bytes, bytes, tuple[int, int], int], tuple[NDArray[np.float32], NDArray[np.float32]]
] = {}
_RAY_CACHE_SIZE = 4


def pixel_rays(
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
    und = cv2.undistortPoints(border.reshape(-1, 1, 2), K, dist, criteria=UNDISTORT_CRITERIA).reshape(-1, 2)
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


def render_view(
    board: BoardSpec,
    T_cam_board: Array,
    rays: tuple[NDArray[np.float32], NDArray[np.float32]],
    K: Array,
    size: tuple[int, int],
    supersample: int,
    levels: tuple[float, float, float, float],
    blur_sigma_px: float,
    noise_sigma: float,
    rng: np.random.Generator,
) -> NDArray[np.uint8]:
    """Render one raw image of the board (see the module docstring for the method).

    Args:
        board: the target.
        T_cam_board: (4, 4) board pose in the camera frame, metres.
        rays: the camera's :func:`pixel_rays`.
        K: (3, 3) camera matrix.
        size: (width, height), pixels.
        supersample: samples per pixel side of ``rays``.
        levels: (black, white, background, background ramp) grey levels.
        blur_sigma_px: Gaussian blur of the final image, pixels; 0 = none.
        noise_sigma: Gaussian image noise, grey levels (of 255).
        rng: draws the noise.
    """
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
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    img = np.asarray(img, np.float32) + np.asarray(rng.normal(0.0, noise_sigma, img.shape), np.float32)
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
