"""Calibration targets (chessboard, ChArUco) and the detection of their corners in one raw image.

A board spec gives the corner ids, their board-frame positions and the printed texture. :func:`detect_board`
finds the corners (``cv2.findChessboardCornersSB`` or the classic ``cv2.findChessboardCorners`` +
``cv2.cornerSubPix`` for chessboards, ``cv2.aruco.CharucoDetector`` for ChArUco boards, where partial views are
allowed) and refines them with :func:`refine_saddle`. Each corner carries an id so that the two images of a pair
are matched by id (the ids of a chessboard are its row-major corner indices, see :func:`common_corners`).

Frames and units: board points are in the board frame (metres, z = 0 on the board).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ChessboardSpec:
    """A chessboard target described by its inner corners.

    Board frame: origin at the first inner corner, x along a row of ``cols`` corners, y along the ``rows``
    direction, z = 0 on the board. Corner id ``i = r * cols + c`` sits at ``(c * square_m, r * square_m, 0)``.
    """

    kind: ClassVar[str] = "chessboard"
    cols: int  # inner corners along the board's x axis (OpenCV pattern width)
    rows: int  # inner corners along the board's y axis (OpenCV pattern height)
    square_m: float  # side of one square, metres

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2:
            raise ConfigError(f"a chessboard needs at least 2x2 inner corners, got {self.cols}x{self.rows}")
        if not self.square_m > 0:
            raise ConfigError(f"square size must be > 0 m, got {self.square_m}")

    @property
    def n_corners(self) -> int:
        """Number of corners (ids run from 0 to ``n_corners - 1``)."""
        return self.cols * self.rows

    def object_points(self) -> Array:
        """(n_corners, 3) float64 board-frame positions of all corners by id, metres."""
        c, r = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        pts = np.zeros((self.n_corners, 3))
        pts[:, 0] = c.ravel() * self.square_m
        pts[:, 1] = r.ravel() * self.square_m
        return pts

    def describe(self) -> str:
        """Short human-readable description, e.g. ``9x6 chessboard (inner corners), 25.0 mm squares``."""
        return f"{self.cols}x{self.rows} chessboard (inner corners), {self.square_m * 1000:.1f} mm squares"

    def texture(self, px_per_square: int) -> tuple[NDArray[np.uint8], Array]:
        """The printed board as an image, with one white square of margin around the squares.

        Args:
            px_per_square: texture pixels per square side.

        Returns:
            ``(image, origin)``: (H, W) uint8 image (0 black, 255 white) and the (2,) texture coordinates
            (continuous, pixel edges at integers) of the board-frame origin; a board point ``(x, y)`` in metres
            lies at ``origin + (x, y) * px_per_square / square_m``.
        """
        n_x, n_y = self.cols + 1, self.rows + 1  # squares
        margin = 1
        tex = np.full(((n_y + 2 * margin) * px_per_square, (n_x + 2 * margin) * px_per_square), 255, np.uint8)
        for j in range(n_y):
            for i in range(n_x):
                if (i + j) % 2 == 0:  # the top-left square is black, as in OpenCV's printed pattern
                    y0, x0 = (j + margin) * px_per_square, (i + margin) * px_per_square
                    tex[y0 : y0 + px_per_square, x0 : x0 + px_per_square] = 0
        origin = np.array([(margin + 1) * px_per_square, (margin + 1) * px_per_square], dtype=np.float64)
        return tex, origin


@dataclass(frozen=True)
class CharucoSpec:
    """A ChArUco target (``cv2.aruco.CharucoBoard``) described by its squares and markers.

    Board frame: OpenCV's, origin at the outer top-left corner of the squares, x along ``squares_x``, y down
    the board; corner ids and positions are those of ``CharucoBoard.getChessboardCorners()``.
    """

    kind: ClassVar[str] = "charuco"
    squares_x: int  # squares along the board's x axis
    squares_y: int  # squares along the board's y axis
    square_m: float  # side of one square, metres
    marker_m: float  # side of one ArUco marker, metres (< square_m)
    dictionary: str = "DICT_5X5_100"  # name of the predefined ArUco dictionary in cv2.aruco
    legacy_pattern: bool = False  # pre-OpenCV-4.6 layout for boards with an even number of rows

    def __post_init__(self) -> None:
        if self.squares_x < 2 or self.squares_y < 2:
            raise ConfigError(
                f"a ChArUco board needs at least 2x2 squares, got {self.squares_x}x{self.squares_y}"
            )
        if not 0 < self.marker_m < self.square_m:
            raise ConfigError(
                f"marker size {self.marker_m} m must be > 0 and smaller than the square {self.square_m} m"
            )
        if not hasattr(cv2.aruco, self.dictionary) or not self.dictionary.startswith("DICT_"):
            raise ConfigError(
                f"unknown ArUco dictionary '{self.dictionary}' (e.g. DICT_5X5_100, DICT_4X4_50)"
            )
        n_markers = (self.squares_x * self.squares_y) // 2
        n_dict = int(
            cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)).bytesList.shape[0]
        )
        if n_markers > n_dict:
            raise ConfigError(f"the board needs {n_markers} markers but {self.dictionary} has only {n_dict}")

    def cv_board(self) -> Any:
        """The ``cv2.aruco.CharucoBoard`` of this description."""
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        board = cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary
        )
        board.setLegacyPattern(self.legacy_pattern)
        return board

    @property
    def n_corners(self) -> int:
        """Number of chessboard corners of the board (ids run from 0 to ``n_corners - 1``)."""
        return (self.squares_x - 1) * (self.squares_y - 1)

    def object_points(self) -> Array:
        """(n_corners, 3) float64 board-frame positions of all chessboard corners by id, metres."""
        return np.asarray(self.cv_board().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)

    def describe(self) -> str:
        """Short human-readable description."""
        return (
            f"{self.squares_x}x{self.squares_y} ChArUco board ({self.dictionary}), "
            f"{self.square_m * 1000:.1f} mm squares, {self.marker_m * 1000:.1f} mm markers"
        )

    def texture(self, px_per_square: int) -> tuple[NDArray[np.uint8], Array]:
        """The printed board (``CharucoBoard.generateImage``) with half a square of white margin.

        Returns:
            ``(image, origin)`` as in :meth:`ChessboardSpec.texture`.
        """
        margin = max(px_per_square // 2, 1)
        size = (self.squares_x * px_per_square + 2 * margin, self.squares_y * px_per_square + 2 * margin)
        # With the image size an exact multiple of the square plus the margins, generateImage puts the square
        # edges exactly on texture pixel edges (checked in tests/calibration/test_boards.py).
        tex = self.cv_board().generateImage(size, marginSize=margin, borderBits=1)
        return np.asarray(tex, dtype=np.uint8), np.array([margin, margin], dtype=np.float64)


BoardSpec = ChessboardSpec | CharucoSpec


@dataclass(frozen=True)
class BoardDetection:
    """Board corners found in one image.

    Attributes:
        ids: (N,) int64 corner ids (see the board's ``object_points``), increasing.
        image_points_px: (N, 2) float64 corner positions in the raw image, pixels (pixel centres at integers).
        object_points_m: (N, 3) float64 board-frame positions of the same corners, metres.
    """

    ids: NDArray[np.int64]
    image_points_px: Array
    object_points_m: Array

    def __len__(self) -> int:
        return int(self.ids.size)


def _as_gray(image: NDArray[Any]) -> NDArray[np.uint8]:
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    return image


def _canonical_chessboard_order(corners: Array, cols: int, rows: int) -> Array:
    """Resolve the 180° ambiguity of a chessboard's corner order: the first corner is the top-left one.

    Both images of a pair see the board from nearly the same direction, so the same rule picks the same
    labelling in both (needed by the stereo step, which pairs corners by id).
    """
    first, last = corners[0], corners[-1]
    if first[0] + first[1] > last[0] + last[1]:
        return corners[::-1].copy()
    return corners


def _subpix_window(corners: Array, cols: int) -> int:
    """Half-size of the cornerSubPix window: below half the smallest distance between neighbour corners."""
    grid = corners.reshape(-1, cols, 2)
    d = [np.linalg.norm(np.diff(grid, axis=1), axis=2).min()] if cols > 1 else []
    if grid.shape[0] > 1:
        d.append(np.linalg.norm(np.diff(grid, axis=0), axis=2).min())
    spacing = float(min(d))
    return int(np.clip(0.4 * spacing, 2, 11))


def _min_spacing(points: Array) -> float:
    """Smallest distance between two of the points, pixels (inf for fewer than two)."""
    if points.shape[0] < 2:
        return math.inf
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    d[np.diag_indices_from(d)] = np.inf
    return float(d.min())


def refine_saddle(
    image: NDArray[Any], points_px: Array, sigma_px: float = 1.5, radius_px: int = 3, iterations: int = 4
) -> Array:
    """Refine X-corners to the saddle point of the smoothed image.

    An X-junction of two straight edges is point-symmetric about the crossing, so the Gaussian-smoothed image
    has a stationary point (a saddle on a chessboard) exactly there, whatever the perspective (locally). Each corner is refined by fitting
    a quadratic surface to a Gaussian-weighted (2r+1)^2 window of the smoothed image and moving to its
    stationary point; this removes the pixel-phase bias of the gradient-orthogonality estimator of
    ``cv2.cornerSubPix`` on sharp images (0.08 px on rendered boards, see docs/calibration.md). Corners whose
    fit is degenerate, or would move by more than the window radius, keep their input position.

    Args:
        image: (H, W) grey image.
        points_px: (N, 2) initial corner positions, pixels.
        sigma_px: smoothing of the image, pixels; the window radius should be below half the corner spacing.
        radius_px: window half-size r, pixels.
        iterations: re-centring steps.

    Returns:
        (N, 2) float64 refined positions.
    """
    gray = _as_gray(image).astype(np.float32)
    g = cv2.GaussianBlur(gray, (0, 0), sigma_px)
    r = int(radius_px)
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1].astype(np.float64)
    X, Y = dx.ravel(), dy.ravel()
    w = np.exp(-(X**2 + Y**2) / (2.0 * (0.7 * r) ** 2))
    A = np.stack([X * X, X * Y, Y * Y, X, Y, np.ones_like(X)], axis=1)
    # Weighted least squares with a fixed design matrix: one pseudo-inverse serves every window.
    solve = np.linalg.pinv(A * w[:, None]) * w[None, :]
    h, wid = g.shape
    out = np.asarray(points_px, dtype=np.float64).copy()
    for k in range(out.shape[0]):
        c = out[k].copy()
        ok = False
        for _ in range(iterations):
            ci = np.round(c).astype(int)
            if ci[0] - r < 0 or ci[1] - r < 0 or ci[0] + r >= wid or ci[1] + r >= h:
                ok = False
                break
            patch = g[ci[1] - r : ci[1] + r + 1, ci[0] - r : ci[0] + r + 1].astype(np.float64).ravel()
            a, b, cc, d, e, _ = solve @ patch
            M = np.array([[2 * a, b], [b, 2 * cc]])
            # Any non-degenerate stationary point is accepted: point symmetry puts it at the crossing even where
            # the smoothed corner is an extremum (the white gaps around ChArUco markers on small boards).
            if abs(np.linalg.det(M)) < 1e-6 * (a * a + b * b + cc * cc) + 1e-12:
                ok = False
                break
            step = np.linalg.solve(M, -np.array([d, e]))
            if np.abs(step).max() > r:
                ok = False
                break
            c = ci + step
            ok = True
        if ok and np.linalg.norm(c - points_px[k]) <= r:
            out[k] = c
    return out


def _saddle_refined(gray: NDArray[np.uint8], points: Array, clear_fraction: float = 0.35) -> Array:
    """Saddle refinement with the window scaled to the corner spacing (skipped on tiny boards).

    ``clear_fraction`` is the distance from a corner to the nearest other structure as a fraction of the
    corner spacing (0.35 for a chessboard; the white gap around the markers for ChArUco).
    """
    spacing = _min_spacing(points)
    radius = int(min(3, math.floor(clear_fraction * spacing)))
    if radius < 2:
        return points
    return refine_saddle(gray, points, sigma_px=min(1.5, 0.5 * radius), radius_px=radius)


def detect_board(
    image: NDArray[Any],
    board: BoardSpec,
    detector: Literal["sb", "classic"] = "classic",
    min_corners: int = 6,
    refine: bool = True,
) -> BoardDetection | None:
    """Find the corners of ``board`` in one raw image.

    Args:
        image: (H, W) grey or (H, W, 3) BGR image.
        board: the target.
        detector: chessboards only: ``"sb"`` for ``cv2.findChessboardCornersSB`` (with its accuracy flag),
            ``"classic"`` for ``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``.
        min_corners: ChArUco only: fewer interpolated corners than this count as no detection.
        refine: refine the corners with :func:`refine_saddle` (default; measured more accurate).

    Returns:
        The detection, or ``None`` when the board is not found (a chessboard must be seen whole).
    """
    gray = _as_gray(image)
    if isinstance(board, ChessboardSpec):
        return _detect_chessboard(gray, board, detector, refine)
    return _detect_charuco(gray, board, min_corners, refine)


def _detect_chessboard(
    gray: NDArray[np.uint8], board: ChessboardSpec, detector: Literal["sb", "classic"], refine: bool
) -> BoardDetection | None:
    """:func:`detect_board` for a chessboard: all corners or none, in the canonical order."""
    size = (board.cols, board.rows)
    if detector == "sb":
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        found, corners = cv2.findChessboardCornersSB(gray, size, flags=flags)
    elif detector == "classic":
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        found, corners = cv2.findChessboardCorners(gray, size, flags=flags)
        if found:
            corners = np.asarray(corners, np.float32).reshape(-1, 1, 2)
            win = _subpix_window(corners.reshape(-1, 2).astype(np.float64), board.cols)
            crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
            corners = cv2.cornerSubPix(gray, corners, (win, win), (-1, -1), crit)
    else:
        raise ConfigError(f"unknown chessboard detector '{detector}' (sb or classic)")
    if not found or corners is None:
        return None
    pts = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] != board.n_corners:
        return None
    pts = _canonical_chessboard_order(pts, board.cols, board.rows)
    if refine:
        pts = _saddle_refined(gray, pts)
    ids = np.arange(board.n_corners, dtype=np.int64)
    return BoardDetection(ids, pts, board.object_points())


def _detect_charuco(
    gray: NDArray[np.uint8], board: CharucoSpec, min_corners: int, refine: bool
) -> BoardDetection | None:
    """:func:`detect_board` for a ChArUco board: the interpolated corners, by increasing id."""
    cv_board = board.cv_board()
    # One detected neighbour marker is enough to place a corner (OpenCV asks for both by default): corners
    # next to the image border, where the distortion is largest, often have only one of their two markers
    # inside the image. The position is refined on the image anyway (cornerSubPix, then the saddle fit).
    ch_params = cv2.aruco.CharucoParameters()
    ch_params.minMarkers = 1
    charuco = cv2.aruco.CharucoDetector(cv_board, ch_params)
    ch_corners, ch_ids, _, _ = charuco.detectBoard(gray)
    if ch_ids is None or len(ch_ids) < max(min_corners, 4):
        return None
    obj, img = cv_board.matchImagePoints(ch_corners, ch_ids)
    ids = np.asarray(ch_ids, dtype=np.int64).ravel()
    order = np.argsort(ids)
    obj_pts = np.asarray(obj, dtype=np.float64).reshape(-1, 3)[order]
    img_pts = np.asarray(img, dtype=np.float64).reshape(-1, 2)[order]
    if refine:
        # The window must stay inside the white gap between a corner and the markers next to it.
        gap = 0.5 * (board.square_m - board.marker_m) / board.square_m
        img_pts = _saddle_refined(gray, img_pts, clear_fraction=gap)
    return BoardDetection(ids[order], img_pts, obj_pts)


def match_chessboard_labelling(left: BoardDetection, right: BoardDetection) -> BoardDetection:
    """Give the right chessboard detection the left one's labelling (undo a 180° flip between the images).

    A chessboard's corner order is ambiguous up to a 180° rotation of the board; per image
    :func:`_canonical_chessboard_order` picks one, but a board seen at about 90° in-plane can end up labelled
    differently in the two images. The two cameras of a rig look in nearly the same direction, so the image
    vector from the first to the last corner points the same way in both images when the labels agree.
    """
    v_l = left.image_points_px[-1] - left.image_points_px[0]
    v_r = right.image_points_px[-1] - right.image_points_px[0]
    if float(v_l @ v_r) >= 0:
        return right
    return BoardDetection(right.ids, right.image_points_px[::-1].copy(), right.object_points_m)


def common_corners(a: BoardDetection, b: BoardDetection) -> tuple[Array, Array, Array]:
    """Object points and the two image point sets of the corners seen in both images (by id)."""
    common, ia, ib = np.intersect1d(a.ids, b.ids, assume_unique=True, return_indices=True)
    return a.object_points_m[ia], a.image_points_px[ia], b.image_points_px[ib]


def suggest_chessboard_size(images: Sequence[NDArray[Any]], board: ChessboardSpec) -> tuple[int, int] | None:
    """The inner-corner count of the chessboard actually seen, when the given one was not found.

    Tries the eight neighbours ``(cols ± 1, rows ± 1)`` of the given size (squares counted instead of inner
    corners, or one row miscounted) on the images; ``findChessboardCorners`` finds a board in either
    orientation, so swapping cols and rows needs no extra try.

    Args:
        images: a few grey images (the search is only run when no board was found, so it may be slow).
        board: the board that was asked for.

    Returns:
        ``(cols, rows)`` of the first size found, or ``None``.
    """
    c, r = board.cols, board.rows
    candidates = [
        (c + dc, r + dr)
        for dc, dr in ((-1, -1), (-1, 0), (0, -1), (1, 1), (1, 0), (0, 1), (-1, 1), (1, -1))
        if c + dc >= 2 and r + dr >= 2
    ]
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    for image in images:
        gray = _as_gray(image)
        for size in candidates:
            found, _ = cv2.findChessboardCorners(gray, size, flags=flags)
            if found:
                return size
    return None
