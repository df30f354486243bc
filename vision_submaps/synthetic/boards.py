"""Rendered calibration boards seen by a stereo rig with known intrinsics, distortion and extrinsics.

The board poses are drawn at random and chosen greedily so that the corners cover the whole image after a few
views; each view is then rendered exactly by :mod:`vision_submaps.synthetic.board_render` (per-pixel rays of
the true camera model, area sampling), as RAW (distorted, unrectified) images with mild blur and noise.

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

from vision_submaps.calibration.boards import BoardSpec, CharucoSpec, ChessboardSpec
from vision_submaps.camera.opencv_yaml import write_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import ConfigError, OutputError
from vision_submaps.core.geometry import se3, so3_exp
from vision_submaps.synthetic.board_render import UNDISTORT_CRITERIA, pixel_rays, project_board, render_view

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]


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
    extent: tuple[Array, Array],
) -> Array:
    """A board pose whose centre lies on the ray of image point ``aim`` (fractions of width, height);
    ``extent`` is the board's ``_board_frame_extent``."""
    w, h = rig.image_size
    centre, outer = extent
    board_w = float(np.linalg.norm(outer[1] - outer[0]))
    depth = rig.K_left[0, 0] * board_w / (frac * w)
    tilt = math.radians(cfg.max_tilt_deg) * math.sqrt(rng.uniform(0.05, 1.0))
    axis_angle = rng.uniform(0, 2 * math.pi)
    roll = math.radians(rng.uniform(-cfg.max_roll_deg, cfg.max_roll_deg))
    R = so3_exp(tilt * np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])) @ so3_exp(
        [0.0, 0.0, roll]
    )
    pix = np.array([aim[0] * w, aim[1] * h], dtype=np.float64)
    ray = cv2.undistortPoints(pix.reshape(1, 1, 2), rig.K_left, rig.dist_left, criteria=UNDISTORT_CRITERIA)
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


def _candidate_aim(rng: np.random.Generator, partial: bool) -> Array:
    """The image point (fractions of width, height) that a candidate board's centre is aimed at."""
    if not partial:
        return rng.uniform(0.05, 0.95, 2)
    # Half of the candidates straddle an image corner, half an edge: the greedy choice in _sample_pose then
    # picks the ones that put corners into the not-yet-covered border cells, image corners included.
    side = rng.integers(8)
    t, edge = rng.uniform(0.15, 0.85), rng.uniform(-0.05, 0.05)
    a, b = rng.uniform(0.0, 0.15, 2)
    return np.array(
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


def _candidate_corners(
    board: BoardSpec,
    rig: StereoRig,
    cfg: BoardRenderConfig,
    T_lb: Array,
    partial: bool,
    obj: Array,
    outer: Array,
) -> tuple[Array, Array] | None:
    """The true corner projections (left, right) of a candidate pose, or ``None`` when the pose is not valid.

    Args:
        board: the target.
        rig: the true rig.
        cfg: the spacing and marker-size limits.
        T_lb: (4, 4) candidate board pose in the left camera frame.
        partial: the view should show the board partly (else whole, with a margin, in both images).
        obj: (N, 3) the board's corners (``board.object_points()``).
        outer: (4, 3) the outer corners of the squares area (``_board_frame_extent``).
    """
    w, h = rig.image_size
    T_rb = se3(rig.R_right_left, rig.t_right_left_m) @ T_lb
    # The board must face both cameras (its normal pointing away from them).
    if (T_lb[:3, 2] @ T_lb[:3, 3]) <= 0 or (T_rb[:3, 2] @ T_rb[:3, 3]) <= 0:
        return None
    # The cheap tests first (most candidates fail one): the outer corners of a full view, the left image's
    # visible fraction of a partial one; the outcome is that of testing everything.
    if not partial:
        margin = 3.0
        for T, K, dist in ((T_lb, rig.K_left, rig.dist_left), (T_rb, rig.K_right, rig.dist_right)):
            o = project_board(T, outer, K, dist, rig.image_size)
            inside = (
                np.all(np.isfinite(o))
                and o[:, 0].min() >= margin
                and o[:, 0].max() <= w - 1 - margin
                and o[:, 1].min() >= margin
                and o[:, 1].max() <= h - 1 - margin
            )
            if not inside:
                return None
    cl = project_board(T_lb, obj, rig.K_left, rig.dist_left, rig.image_size)
    vis_l = np.isfinite(cl[:, 0])
    if partial and not 0.25 <= vis_l.mean() <= 0.85:
        return None
    cr = project_board(T_rb, obj, rig.K_right, rig.dist_right, rig.image_size)
    vis_r = np.isfinite(cr[:, 0])
    if (partial and vis_r.mean() < 0.25) or (not partial and not (vis_l.all() and vis_r.all())):
        return None
    spacing = min(_neighbour_spacing(cl, board), _neighbour_spacing(cr, board))
    if spacing < cfg.min_spacing_px:
        return None
    if isinstance(board, CharucoSpec) and spacing * board.marker_m / board.square_m < cfg.min_marker_px:
        return None  # the markers' code bits would be too small to decode
    return cl, cr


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
    extent = _board_frame_extent(board)
    outer = extent[1]
    obj = board.object_points()
    best: tuple[float, Array] | None = None
    n_valid = 0
    for _attempt in range(40 * n_candidates):
        if n_valid >= n_candidates:
            break
        frac = rng.uniform(cfg.min_width_fraction, cfg.max_width_fraction)
        aim = _candidate_aim(rng, partial)
        T_lb = _random_pose(board, rig, cfg, rng, aim, frac, extent)
        corners = _candidate_corners(board, rig, cfg, T_lb, partial, obj, outer)
        if corners is None:
            continue
        cl, cr = corners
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
    rays_l = pixel_rays(rig.K_left, rig.dist_left, rig.image_size, s)
    rays_r = pixel_rays(rig.K_right, rig.dist_right, rig.image_size, s)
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
    effects = (config.blur_sigma_px, config.noise_sigma)
    left = render_view(board, T_lb, rays_l, rig.K_left, rig.image_size, s, levels, *effects, rng)
    right = render_view(board, T_rb, rays_r, rig.K_right, rig.image_size, s, levels_r, *effects, rng)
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
