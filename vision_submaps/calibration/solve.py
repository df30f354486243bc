"""Stereo rig calibration from chessboard or ChArUco image pairs: detection, calibration and report.

The pipeline is plain calls chained in :func:`calibrate_folder`:

1. :func:`find_image_pairs` pairs the left and right images of a folder (three layouts, see
   ``docs/calibration.md``); :func:`load_pairs` reads them and checks that all have one size.
2. :func:`detect_board` finds the board corners in every image (``cv2.findChessboardCornersSB`` or the classic
   ``cv2.findChessboardCorners`` + ``cv2.cornerSubPix`` for chessboards, ``cv2.aruco.CharucoDetector`` for
   ChArUco boards, where partial views are allowed). Each corner carries an id so that the two images of a pair
   are matched by id (the ids of a chessboard are its row-major corner indices).
3. :func:`calibrate_from_detections` calibrates each camera (``cv2.calibrateCameraExtended``) and then the pair
   (``cv2.stereoCalibrateExtended``) on the views where both cameras see enough common corners. Both steps run
   a robust loop that drops the worst view while its RMS is far above the median, and name the dropped views.
4. The result carries the :class:`~vision_submaps.camera.rig.StereoRig`, per-view errors, the rectified epipolar error
   of the corners, corner coverage and parameter standard deviations; :func:`write_report` writes
   ``report.json`` and PNG figures.

Frames and units: board points are in the board frame (metres, z = 0 on the board); ``R``/``T`` of the rig map
left-camera points into the right camera frame, ``p_right = R p_left + T``, with T in metres (the unit of the
square size given by the user).
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import CalibrationError, ConfigError, InputError
from vision_submaps.core.formats import IMAGE_SUFFIXES, list_images

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: Distortion models: name -> (OpenCV calibration flags, number of coefficients written to the rig file).
DISTORTION_MODELS: dict[str, tuple[int, int]] = {
    "radtan5": (0, 5),  # k1 k2 p1 p2 k3
    "radtan4": (cv2.CALIB_FIX_K3, 4),  # k1 k2 p1 p2 (the EuRoC/Kalibr "radtan" model)
    "rational": (cv2.CALIB_RATIONAL_MODEL, 8),  # k1 k2 p1 p2 k3 k4 k5 k6
}
_DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
_CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)


# ---------------------------------------------------------------------------------------------- boards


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
        # edges exactly on texture pixel edges (checked in tests/test_boards.py).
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


# ---------------------------------------------------------------------------------------------- input


@dataclass(frozen=True)
class ImagePair:
    """One left/right calibration pair.

    Attributes:
        name: the view's name in reports (the common part of the two file names, e.g. ``01``).
        left: left image file.
        right: right image file.
    """

    name: str
    left: Path
    right: Path


_SIDE_PATTERNS = (
    # left01.jpg / right01.jpg, Left_3.png, ...
    re.compile(r"^(?P<side>left|right)(?P<key>.*)$", re.IGNORECASE),
    # 01_left.jpg / 01-right.png / img01left.png
    re.compile(r"^(?P<key>.*?)[_\-.]?(?P<side>left|right)$", re.IGNORECASE),
)


def _natural_key(name: str) -> tuple[Any, ...]:
    return tuple(int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name))


def find_image_pairs(folder: str | Path) -> list[ImagePair]:
    """Pair the left and right images of a calibration folder.

    Accepted layouts (checked in this order):
        * subfolders ``left/`` and ``right/`` holding images with equal file stems (``left/01.png``,
          ``right/01.png``);
        * ``left<key>.<ext>`` / ``right<key>.<ext>`` in the folder (OpenCV's sample: ``left01.jpg``);
        * ``<key>_left.<ext>`` / ``<key>_right.<ext>`` (also ``-``, ``.`` or nothing before the side).

    Matching of ``left``/``right`` is case-insensitive. Pairs are sorted naturally by key.

    Raises:
        InputError: the folder is missing, holds no images, the images follow none of the layouts, or some
            images have no partner (the message lists them).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "calibration image folder not found")
    lefts: dict[str, Path] = {}
    rights: dict[str, Path] = {}
    sub_l, sub_r = folder / "left", folder / "right"
    if sub_l.is_dir() and sub_r.is_dir():
        lefts = {p.stem: p for p in list_images(sub_l)}
        rights = {p.stem: p for p in list_images(sub_r)}
        if not lefts and not rights:
            raise InputError(folder, "the left/ and right/ subfolders hold no images")
    else:
        images = list_images(folder)
        if not images:
            raise InputError(
                folder, f"no images ({', '.join(IMAGE_SUFFIXES)}) and no left/ + right/ subfolders"
            )
        unmatched: list[str] = []
        for p in images:
            for pat in _SIDE_PATTERNS:
                m = pat.match(p.stem)
                if m:
                    key = m.group("key").strip("_-.") or "0"
                    (lefts if m.group("side").lower() == "left" else rights)[key] = p
                    break
            else:
                unmatched.append(p.name)
        if not lefts and not rights:
            raise InputError(
                folder,
                "no image names say left or right (expected left01.jpg/right01.jpg, 01_left.png/01_right.png "
                f"or left/ and right/ subfolders); found e.g. {', '.join(unmatched[:5])}",
            )
    only_l = sorted(set(lefts) - set(rights), key=_natural_key)
    only_r = sorted(set(rights) - set(lefts), key=_natural_key)
    if only_l or only_r:
        parts = []
        if only_l:
            parts.append("left images without a right partner: " + ", ".join(lefts[k].name for k in only_l))
        if only_r:
            parts.append("right images without a left partner: " + ", ".join(rights[k].name for k in only_r))
        raise InputError(
            folder, f"{len(lefts)} left and {len(rights)} right images do not pair up; " + "; ".join(parts)
        )
    return [ImagePair(k, lefts[k], rights[k]) for k in sorted(lefts, key=_natural_key)]


def _read_gray(path: Path) -> NDArray[np.uint8]:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError(path, "cannot read the image")
    return np.asarray(img, dtype=np.uint8)


def load_pairs(
    pairs: Sequence[ImagePair],
) -> tuple[list[tuple[NDArray[np.uint8], NDArray[np.uint8]]], tuple[int, int]]:
    """Read the pairs as grey images and check that every image has the same size.

    Returns:
        The (left, right) images in the order of ``pairs`` and the common (width, height).

    Raises:
        InputError: an image cannot be read, or images differ in size (the message names them).
    """
    if not pairs:
        raise InputError(Path("."), "no image pairs given")
    images = []
    sizes: dict[tuple[int, int], list[str]] = {}
    for pair in pairs:
        left, right = _read_gray(pair.left), _read_gray(pair.right)
        images.append((left, right))
        for path, img in ((pair.left, left), (pair.right, right)):
            sizes.setdefault((img.shape[1], img.shape[0]), []).append(path.name)
    if len(sizes) > 1:
        common = max(sizes, key=lambda s: len(sizes[s]))
        odd = "; ".join(f"{w}x{h}: {', '.join(names)}" for (w, h), names in sizes.items() if (w, h) != common)
        raise InputError(
            pairs[0].left.parent,
            f"images have different sizes (most are {common[0]}x{common[1]}; {odd}); all must match",
        )
    return images, next(iter(sizes))


# ---------------------------------------------------------------------------------------------- calibration


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of the stereo calibration (defaults measured on rendered boards, see docs/calibration.md)."""

    model: str = "radtan5"  # distortion model: radtan5 (k1 k2 p1 p2 k3), radtan4 (k3 = 0), rational (8 coefs)
    detector: Literal["sb", "classic"] = "classic"  # chessboard corner detector (ChArUco: CharucoDetector)
    refine: bool = True  # refine corners to the saddle point of the smoothed image (refine_saddle)
    stereo_mode: Literal["fix", "guess"] = "guess"  # stereo step: refine the intrinsics jointly, or fix them
    min_corners: int = 8  # fewest (common) corners for a view to be used, corners
    outlier_factor: float = 3.0  # a view is an outlier when its RMS > outlier_factor * median RMS ...
    outlier_min_px: float = 1.0  # ... and > outlier_min_px, pixels
    corner_outlier_factor: float = 3.0  # drop single corners with residual > this x RMS (0 = keep all)
    max_dropped_fraction: float = 0.3  # never drop more than this fraction of the views as outliers
    min_views: int = 3  # fewer usable stereo views is an error
    warn_views: int = 10  # fewer usable stereo views gives a warning
    coverage_grid: tuple[int, int] = (8, 6)  # cells (x, y) of the coverage check over the image
    min_coverage: float = 0.5  # warn when the fraction of grid cells holding a corner is below this
    min_border_coverage: float = 0.4  # warn when the fraction of the grid's border cells holding one is below

    def __post_init__(self) -> None:
        if self.model not in DISTORTION_MODELS:
            raise ConfigError(
                f"unknown distortion model '{self.model}' (choose from {', '.join(DISTORTION_MODELS)})"
            )
        if self.detector not in ("sb", "classic"):
            raise ConfigError(f"unknown chessboard detector '{self.detector}' (sb or classic)")
        if self.stereo_mode not in ("fix", "guess"):
            raise ConfigError(f"unknown stereo mode '{self.stereo_mode}' (fix or guess)")
        if self.min_views < 3:
            raise ConfigError(f"min_views must be >= 3, got {self.min_views}")
        if self.min_corners < 4:
            raise ConfigError(f"min_corners must be >= 4, got {self.min_corners}")


@dataclass(frozen=True)
class CameraCalibration:
    """Calibration of one camera.

    Attributes:
        K: (3, 3) camera matrix, pixels.
        dist: (k,) distortion coefficients in OpenCV order (k = 4, 5 or 8 by model).
        rms_px: overall reprojection RMS over the used views, pixels.
        per_view_rms_px: view name -> reprojection RMS of the views used in the final fit, pixels.
        used_views: names of the views used in the final fit.
        dropped_views: view name -> RMS (pixels) at the time the view was dropped as an outlier.
        std: parameter name (fx, fy, cx, cy, k1, ...) -> standard deviation from ``calibrateCameraExtended``
            (pixels for fx..cy, unitless for distortion).
        n_corners: corners used in the final fit.
    """

    K: Array
    dist: Array
    rms_px: float
    per_view_rms_px: dict[str, float]
    used_views: tuple[str, ...]
    dropped_views: dict[str, float]
    std: dict[str, float]
    n_corners: int


@dataclass(frozen=True)
class Coverage:
    """How much of one image the used corners cover.

    Attributes:
        cell_fraction: fraction of the cells of the coverage grid holding at least one corner.
        border_fraction: the same over the cells along the image border only (where distortion is largest).
        hull_fraction: area of the convex hull of all corners over the image area.
        counts: (gy, gx) int64 corners per grid cell (row y, column x).
    """

    cell_fraction: float
    border_fraction: float
    hull_fraction: float
    counts: NDArray[np.int64]


@dataclass(frozen=True)
class StereoCalibrationResult:
    """Everything the calibration produced: the rig and the figures of merit of the report.

    Attributes:
        rig: the calibrated stereo rig.
        board: the target used.
        config: the settings used.
        left, right: per-camera calibrations.
        stereo_rms_px: RMS of the stereo fit over both cameras, pixels.
        stereo_per_view_rms_px: view name -> (left RMS, right RMS) in the stereo fit, pixels.
        stereo_views: names of the views used by the stereo fit.
        stereo_dropped_views: view name -> RMS (pixels, both cameras) when dropped from the stereo fit.
        epipolar_median_px, epipolar_p95_px: median and 95th percentile over the stereo views' common corners
            of ``|y_left - y_right|`` after rectification, pixels (one difference per corner pair).
        epipolar_per_view_px: view name -> median rectified ``|y_left - y_right|`` of the view, pixels.
        coverage_left, coverage_right: corner coverage of each image.
        std_extrinsics: ``rx_deg, ry_deg, rz_deg`` (rotation vector of R), ``tx_m, ty_m, tz_m`` (T),
            ``baseline_m``: standard deviations of the stereo extrinsics with the intrinsics held fixed.
        detections: view name -> number of corners found (left, right); 0 when not found.
        image_size: (width, height), pixels.
        warnings: human-readable warnings (few views, weak coverage, ...).
        corners_left, corners_right: all corners used by the per-camera fits, (M, 2) pixels, for the
            coverage figure.
    """

    rig: StereoRig
    board: BoardSpec
    config: CalibrationConfig
    left: CameraCalibration
    right: CameraCalibration
    stereo_rms_px: float
    stereo_per_view_rms_px: dict[str, tuple[float, float]]
    stereo_views: tuple[str, ...]
    stereo_dropped_views: dict[str, float]
    epipolar_median_px: float
    epipolar_p95_px: float
    epipolar_per_view_px: dict[str, float]
    coverage_left: Coverage
    coverage_right: Coverage
    std_extrinsics: dict[str, float]
    detections: dict[str, tuple[int, int]]
    image_size: tuple[int, int]
    warnings: tuple[str, ...]
    corners_left: Array = field(repr=False)
    corners_right: Array = field(repr=False)


def _usable(det: BoardDetection | None, min_corners: int) -> bool:
    """Enough corners, and not all on one line (a degenerate view breaks the homography initialisation)."""
    if det is None or len(det) < min_corners:
        return False
    obj = det.object_points_m[:, :2]
    centred = obj - obj.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    spread = float(np.sqrt(np.mean(np.sum(centred**2, axis=1))))
    return bool(sv[-1] > 1e-3 * max(sv[0], 1e-12) and spread > 0)


def _std_dict(std: Array, n_dist: int) -> dict[str, float]:
    s = np.asarray(std, dtype=np.float64).ravel()
    names = ["fx", "fy", "cx", "cy", *_DIST_NAMES[:n_dist]]
    return {n: float(v) for n, v in zip(names, s[: len(names)], strict=False)}


def _calibrate_camera(
    names: list[str],
    dets: list[BoardDetection],
    image_size: tuple[int, int],
    cfg: CalibrationConfig,
    side: str,
) -> CameraCalibration:
    """Calibrate one camera with the robust loop that drops the worst view while it is an outlier."""
    flags, n_dist = DISTORTION_MODELS[cfg.model]
    active = list(range(len(names)))
    dropped: dict[str, float] = {}
    max_drop = int(cfg.max_dropped_fraction * len(names))
    while True:
        obj = [dets[i].object_points_m.astype(np.float32) for i in active]
        img = [dets[i].image_points_px.astype(np.float32) for i in active]
        try:
            rms, K, D, _, _, std_in, _, pve = cv2.calibrateCameraExtended(
                obj, img, image_size, None, None, flags=flags, criteria=_CALIB_CRITERIA
            )
        except cv2.error as exc:
            raise CalibrationError(
                Path(side),
                f"OpenCV could not calibrate the {side} camera: {str(exc).strip().splitlines()[-1]}",
            ) from None
        errors = np.asarray(pve, dtype=np.float64).ravel()
        med = float(np.median(errors))
        worst = int(np.argmax(errors))
        is_outlier = errors[worst] > cfg.outlier_factor * med and errors[worst] > cfg.outlier_min_px
        if not is_outlier or len(dropped) >= max_drop or len(active) - 1 < cfg.min_views:
            break
        name = names[active[worst]]
        dropped[name] = float(errors[worst])
        logger.info(
            "%s camera: dropping view %s (RMS %.3f px, median %.3f px)", side, name, errors[worst], med
        )
        del active[worst]
    return CameraCalibration(
        K=_clean_K(K),
        dist=np.asarray(D, dtype=np.float64).ravel()[:n_dist].copy(),
        rms_px=float(rms),
        per_view_rms_px={names[i]: float(e) for i, e in zip(active, errors, strict=True)},
        used_views=tuple(names[i] for i in active),
        dropped_views=dropped,
        std=_std_dict(std_in, n_dist),
        n_corners=int(sum(len(dets[i]) for i in active)),
    )


def _match_chessboard_labelling(left: BoardDetection, right: BoardDetection) -> BoardDetection:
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


def _drop_outlier_corners(
    dets: list[BoardDetection | None],
    idx: list[int],
    image_size: tuple[int, int],
    cfg: CalibrationConfig,
    side: str,
) -> list[BoardDetection | None]:
    """Remove single corners whose residual after a first calibration exceeds ``corner_outlier_factor`` x RMS.

    With Gaussian corner noise a residual above 3x the RMS has a probability of about exp(-9); such corners are
    detection glitches (e.g. a ChArUco corner interpolated next to a misread marker). Chessboard views that
    lose a corner keep the others (views are matched by corner id in the stereo step).
    """
    flags, _ = DISTORTION_MODELS[cfg.model]
    obj = [dets[i].object_points_m.astype(np.float32) for i in idx]  # type: ignore[union-attr]
    img = [dets[i].image_points_px.astype(np.float32) for i in idx]  # type: ignore[union-attr]
    try:
        rms, K, D, rvecs, tvecs = cv2.calibrateCamera(obj, img, image_size, None, None, flags=flags)
    except cv2.error:
        return dets  # the main calibration reports the failure with its message
    out = list(dets)
    n_dropped = 0
    for k, i in enumerate(idx):
        det = dets[i]
        if det is None:  # idx holds usable views only
            continue
        proj, _ = cv2.projectPoints(det.object_points_m, rvecs[k], tvecs[k], K, D)
        res = np.linalg.norm(proj.reshape(-1, 2) - det.image_points_px, axis=1)
        keep = res <= cfg.corner_outlier_factor * max(float(rms), 1e-6)
        if not keep.all():
            n_dropped += int((~keep).sum())
            out[i] = BoardDetection(det.ids[keep], det.image_points_px[keep], det.object_points_m[keep])
    if n_dropped:
        logger.info(
            "%s camera: dropped %d outlier corners (> %.1f x RMS %.3f px)",
            side,
            n_dropped,
            cfg.corner_outlier_factor,
            rms,
        )
    return out


def _common(a: BoardDetection, b: BoardDetection) -> tuple[Array, Array, Array]:
    """Object points and the two image point sets of the corners seen in both images (by id)."""
    common, ia, ib = np.intersect1d(a.ids, b.ids, assume_unique=True, return_indices=True)
    return a.object_points_m[ia], a.image_points_px[ia], b.image_points_px[ib]


def _stereo_extrinsic_std(
    obj: list[Array],
    img_l: list[Array],
    img_r: list[Array],
    cams: tuple[Array, Array, Array, Array],
    R: Array,
    T: Array,
    rvecs: Sequence[Array],
    tvecs: Sequence[Array],
) -> dict[str, float]:
    """Standard deviations of the stereo extrinsics with the intrinsics held fixed.

    Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` over the parameters (rotation vector and translation of the
    right-from-left transform, plus each view's left-camera board pose), with the analytic Jacobians of
    ``cv2.projectPoints`` chained through ``cv2.composeRT``; ``sigma^2`` is the residual variance.
    """
    K1, D1, K2, D2 = cams
    r_rl = cv2.Rodrigues(R)[0].ravel()
    t_rl = T.ravel()
    n_views = len(obj)
    n_par = 6 + 6 * n_views
    rows: list[Array] = []
    res: list[Array] = []
    for v in range(n_views):
        rv, tv = np.asarray(rvecs[v], np.float64).ravel(), np.asarray(tvecs[v], np.float64).ravel()
        p_l, J_l = cv2.projectPoints(obj[v], rv, tv, K1, D1)
        r3, t3, dr3dr1, dr3dt1, dr3dr2, dr3dt2, dt3dr1, dt3dt1, dt3dr2, dt3dt2 = cv2.composeRT(
            rv, tv, r_rl, t_rl
        )
        p_r, J_r = cv2.projectPoints(obj[v], r3, t3, K2, D2)
        n = obj[v].shape[0]
        block_l = np.zeros((2 * n, n_par))
        block_l[:, 6 + 6 * v : 9 + 6 * v] = J_l[:, 0:3]
        block_l[:, 9 + 6 * v : 12 + 6 * v] = J_l[:, 3:6]
        Jr_r, Jr_t = J_r[:, 0:3], J_r[:, 3:6]
        block_r = np.zeros((2 * n, n_par))
        block_r[:, 0:3] = Jr_r @ dr3dr2 + Jr_t @ dt3dr2
        block_r[:, 3:6] = Jr_r @ dr3dt2 + Jr_t @ dt3dt2
        block_r[:, 6 + 6 * v : 9 + 6 * v] = Jr_r @ dr3dr1 + Jr_t @ dt3dr1
        block_r[:, 9 + 6 * v : 12 + 6 * v] = Jr_r @ dr3dt1 + Jr_t @ dt3dt1
        rows += [block_l, block_r]
        res += [(p_l.reshape(-1, 2) - img_l[v]).ravel(), (p_r.reshape(-1, 2) - img_r[v]).ravel()]
    J = np.vstack(rows)
    r = np.concatenate(res)
    dof = max(r.size - n_par, 1)
    sigma2 = float(r @ r) / dof
    try:
        cov = sigma2 * np.linalg.inv(J.T @ J)[:6, :6]
    except np.linalg.LinAlgError:
        return {}
    s = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    g = t_rl / np.linalg.norm(t_rl)
    baseline_std = float(np.sqrt(max(g @ cov[3:6, 3:6] @ g, 0.0)))
    return {
        "rx_deg": math.degrees(s[0]),
        "ry_deg": math.degrees(s[1]),
        "rz_deg": math.degrees(s[2]),
        "tx_m": float(s[3]),
        "ty_m": float(s[4]),
        "tz_m": float(s[5]),
        "baseline_m": baseline_std,
    }


def coverage(points_px: Array, image_size: tuple[int, int], grid: tuple[int, int] = (8, 6)) -> Coverage:
    """Corner coverage of an image: occupied grid cells and convex-hull area fraction.

    Args:
        points_px: (M, 2) corner positions, pixels.
        image_size: (width, height), pixels.
        grid: cells (x, y).
    """
    w, h = image_size
    gx, gy = grid
    counts = np.zeros((gy, gx), dtype=np.int64)
    if points_px.size == 0:
        return Coverage(0.0, 0.0, 0.0, counts)
    cx = np.clip((points_px[:, 0] + 0.5) * gx / w, 0, gx - 1e-9).astype(int)
    cy = np.clip((points_px[:, 1] + 0.5) * gy / h, 0, gy - 1e-9).astype(int)
    np.add.at(counts, (cy, cx), 1)
    hull_area = 0.0
    if points_px.shape[0] >= 3:
        hull = cv2.convexHull(points_px.astype(np.float32))
        hull_area = float(cv2.contourArea(hull))
    border = np.ones_like(counts, dtype=bool)
    border[1:-1, 1:-1] = False
    occupied = counts > 0
    return Coverage(float(occupied.mean()), float(occupied[border].mean()), hull_area / float(w * h), counts)


def rectified_epipolar_errors(rig: StereoRig, points_left_px: Array, points_right_px: Array) -> Array:
    """Rectified vertical disparity ``|y_left - y_right|`` of corresponding raw points, pixels.

    Args:
        rig: the rig (its rectification, :meth:`StereoRig.rectify_points`).
        points_left_px: (N, 2) raw left image points, pixels.
        points_right_px: (N, 2) the corresponding raw right image points, pixels.

    Returns:
        (N,) float64 absolute row differences after rectification, pixels.
    """
    if points_left_px.shape[0] == 0:
        return np.zeros(0)
    yl = rig.rectify_points(points_left_px, "left")[:, 1]
    yr = rig.rectify_points(points_right_px, "right")[:, 1]
    return np.abs(np.asarray(yl, np.float64) - np.asarray(yr, np.float64))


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


def _no_board_message(board: BoardSpec, files: Sequence[str]) -> str:
    listed = ", ".join(files[:40]) + (f", ... ({len(files)} in all)" if len(files) > 40 else "")
    if isinstance(board, ChessboardSpec):
        hint = (
            f"no {board.cols}x{board.rows} chessboard (inner corners) was found in any image; check --cols/--rows "
            "(count the inner corners where four squares meet, not the squares)"
        )
    else:
        hint = (
            f"no {board.squares_x}x{board.squares_y} ChArUco board with {board.dictionary} markers was found in any "
            "image; check --squares-x/--squares-y/--dictionary"
        )
    return f"{hint}; files: {listed}"


def calibrate_from_detections(
    names: Sequence[str],
    dets_left: Sequence[BoardDetection | None],
    dets_right: Sequence[BoardDetection | None],
    image_size: tuple[int, int],
    board: BoardSpec,
    config: CalibrationConfig = CalibrationConfig(),
    source: str = "<calibration>",
) -> StereoCalibrationResult:
    """Calibrate both cameras and the pair from per-view corner detections.

    Args:
        names: (V,) view names (used in reports and error messages).
        dets_left: (V,) left detections, ``None`` where the board was not found.
        dets_right: (V,) right detections.
        image_size: (width, height) of all images, pixels.
        board: the target.
        config: calibration settings.
        source: a name for error messages (the image folder).

    Raises:
        CalibrationError: fewer than ``config.min_views`` usable views for a camera or for the pair, or OpenCV
            fails to converge.
    """
    names = list(names)
    if not (len(names) == len(dets_left) == len(dets_right)):
        raise ConfigError(
            f"{len(names)} names but {len(dets_left)} left and {len(dets_right)} right detections"
        )
    warnings: list[str] = []
    detections = {
        n: (len(dl) if dl is not None else 0, len(dr) if dr is not None else 0)
        for n, dl, dr in zip(names, dets_left, dets_right, strict=True)
    }
    cams: dict[str, CameraCalibration] = {}
    cleaned: dict[str, list[BoardDetection | None]] = {}
    for side, dets in (("left", dets_left), ("right", dets_right)):
        idx = [i for i, d in enumerate(dets) if _usable(d, config.min_corners)]
        if len(idx) < config.min_views:
            raise CalibrationError(
                source,
                f"only {len(idx)} usable {side} views (need at least {config.min_views}; a view needs "
                f"{config.min_corners} corners not on one line)",
            )
        if config.corner_outlier_factor > 0:
            dets = _drop_outlier_corners(list(dets), idx, image_size, config, side)
            idx = [i for i in idx if _usable(dets[i], config.min_corners)]
        cleaned[side] = list(dets)
        used = [d for d in (dets[i] for i in idx) if d is not None]
        cams[side] = _calibrate_camera([names[i] for i in idx], used, image_size, config, side)
        if cams[side].dropped_views:
            warnings.append(
                f"{side} camera: dropped outlier views "
                + ", ".join(f"{n} ({e:.2f} px)" for n, e in cams[side].dropped_views.items())
            )
    left, right = cams["left"], cams["right"]
    dets_left, dets_right = cleaned["left"], cleaned["right"]
    # Stereo views: both cameras calibrated with the view and enough common corners.
    used_l, used_r = set(left.used_views), set(right.used_views)
    stereo_names: list[str] = []
    triples: list[tuple[Array, Array, Array]] = []
    for i, name in enumerate(names):
        dl, dr = dets_left[i], dets_right[i]
        if name in used_l and name in used_r and dl is not None and dr is not None:
            if isinstance(board, ChessboardSpec):
                dr = _match_chessboard_labelling(dl, dr)
            obj, il, ir = _common(dl, dr)
            if obj.shape[0] >= config.min_corners and _usable(
                BoardDetection(np.arange(len(obj)), il, obj), 4
            ):
                stereo_names.append(name)
                triples.append((obj, il, ir))
    if len(stereo_names) < config.min_views:
        raise CalibrationError(
            source,
            f"only {len(stereo_names)} views where both cameras see at least {config.min_corners} common corners "
            f"(need at least {config.min_views})",
        )
    flags, n_dist = DISTORTION_MODELS[config.model]
    s_flags = (
        cv2.CALIB_FIX_INTRINSIC if config.stereo_mode == "fix" else cv2.CALIB_USE_INTRINSIC_GUESS | flags
    )
    active = list(range(len(stereo_names)))
    s_dropped: dict[str, float] = {}
    max_drop = int(config.max_dropped_fraction * len(stereo_names))
    while True:
        obj_l = [triples[i][0].astype(np.float32) for i in active]
        img_l = [triples[i][1].astype(np.float32) for i in active]
        img_r = [triples[i][2].astype(np.float32) for i in active]
        try:
            out = cv2.stereoCalibrateExtended(
                obj_l,
                img_l,
                img_r,
                left.K.copy(),
                _pad_dist(left.dist),
                right.K.copy(),
                _pad_dist(right.dist),
                image_size,
                None,
                None,
                flags=s_flags,
                criteria=_CALIB_CRITERIA,
            )
        except cv2.error as exc:
            raise CalibrationError(
                source, f"OpenCV stereo calibration failed: {str(exc).strip().splitlines()[-1]}"
            ) from None
        s_rms, K1, D1, K2, D2, R, T, _, _, rvecs, tvecs, pve = out
        pve = np.asarray(pve, dtype=np.float64).reshape(-1, 2)
        view_rms = np.sqrt(np.mean(pve**2, axis=1))
        med = float(np.median(view_rms))
        worst = int(np.argmax(view_rms))
        is_outlier = view_rms[worst] > config.outlier_factor * med and view_rms[worst] > config.outlier_min_px
        if not is_outlier or len(s_dropped) >= max_drop or len(active) - 1 < config.min_views:
            break
        name = stereo_names[active[worst]]
        s_dropped[name] = float(view_rms[worst])
        logger.info("stereo: dropping view %s (RMS %.3f px, median %.3f px)", name, view_rms[worst], med)
        del active[worst]
    if s_dropped:
        warnings.append(
            "stereo: dropped outlier views " + ", ".join(f"{n} ({e:.2f} px)" for n, e in s_dropped.items())
        )
    K1, K2 = _clean_K(K1), _clean_K(K2)
    D1 = np.asarray(D1, np.float64).ravel()[:n_dist].copy()
    D2 = np.asarray(D2, np.float64).ravel()[:n_dist].copy()
    R = np.asarray(R, np.float64)
    T = np.asarray(T, np.float64).ravel()
    rig = StereoRig(K1, D1, K2, D2, R, T, image_size, source=source)
    used_stereo = tuple(stereo_names[i] for i in active)
    # Rectified epipolar error of the common corners of the used stereo views.
    epi_all: list[Array] = []
    epi_view: dict[str, float] = {}
    for i in active:
        e = rectified_epipolar_errors(rig, triples[i][1], triples[i][2])
        epi_all.append(e)
        epi_view[stereo_names[i]] = float(np.median(e))
    epi = np.concatenate(epi_all)
    std_ext = _stereo_extrinsic_std(
        [triples[i][0] for i in active],
        [triples[i][1] for i in active],
        [triples[i][2] for i in active],
        (K1, _pad_dist(D1), K2, _pad_dist(D2)),
        R,
        T,
        rvecs,
        tvecs,
    )
    # Coverage of the corners each camera's final fit used.
    idx_of = {n: i for i, n in enumerate(names)}

    def corners_of(cal: CameraCalibration, dets: Sequence[BoardDetection | None]) -> Array:
        pts = [dets[idx_of[n]].image_points_px for n in cal.used_views]  # type: ignore[union-attr]
        return np.vstack(pts) if pts else np.zeros((0, 2))

    pts_l, pts_r = corners_of(left, dets_left), corners_of(right, dets_right)
    cov_l = coverage(pts_l, image_size, config.coverage_grid)
    cov_r = coverage(pts_r, image_size, config.coverage_grid)
    for side, cov in (("left", cov_l), ("right", cov_r)):
        if cov.cell_fraction < config.min_coverage or cov.border_fraction < config.min_border_coverage:
            gx, gy = config.coverage_grid
            warnings.append(
                f"weak coverage of the {side} image: corners in {cov.cell_fraction:.0%} of the {gx}x{gy} grid cells "
                f"(want >= {config.min_coverage:.0%}) and {cov.border_fraction:.0%} of its border cells (want >= "
                f"{config.min_border_coverage:.0%}), convex hull {cov.hull_fraction:.0%} of the image; "
                "distortion towards the image borders is extrapolated — add views with the board near the "
                "edges and corners"
            )
    if len(used_stereo) < config.warn_views:
        warnings.append(
            f"only {len(used_stereo)} stereo views were used (at least {config.warn_views} are recommended, "
            "with varied tilts and the board over the whole image)"
        )
    for w in warnings:
        logger.warning("%s", w)
    return StereoCalibrationResult(
        rig=rig,
        board=board,
        config=config,
        left=left,
        right=right,
        stereo_rms_px=float(s_rms),
        stereo_per_view_rms_px={
            stereo_names[i]: (float(pve[k, 0]), float(pve[k, 1])) for k, i in enumerate(active)
        },
        stereo_views=used_stereo,
        stereo_dropped_views=s_dropped,
        epipolar_median_px=float(np.median(epi)),
        epipolar_p95_px=float(np.percentile(epi, 95)),
        epipolar_per_view_px=epi_view,
        coverage_left=cov_l,
        coverage_right=cov_r,
        std_extrinsics=std_ext,
        detections=detections,
        image_size=image_size,
        warnings=tuple(warnings),
        corners_left=pts_l,
        corners_right=pts_r,
    )


def _clean_K(K: Array) -> Array:
    """The camera matrix with exact zeros and one where OpenCV leaves round-off (no skew is estimated)."""
    K = np.asarray(K, dtype=np.float64)
    return np.array([[K[0, 0], 0.0, K[0, 2]], [0.0, K[1, 1], K[1, 2]], [0.0, 0.0, 1.0]])


def _pad_dist(d: Array) -> Array:
    """OpenCV wants 4, 5, 8, 12 or 14 coefficients; 4-coefficient models are passed with k3 = 0."""
    return np.pad(d, (0, 1)) if d.size == 4 else d


def detect_pairs(
    pairs: Sequence[ImagePair],
    images: Sequence[tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    board: BoardSpec,
    config: CalibrationConfig = CalibrationConfig(),
    on_pair: Callable[[int], None] | None = None,
) -> tuple[list[BoardDetection | None], list[BoardDetection | None]]:
    """Detect the board in every image of every pair.

    Args:
        pairs: (V,) the pairs (for messages).
        images: (V,) their (left, right) grey images.
        board: the target.
        config: the detector choice and minimum corner count.
        on_pair: called with the pair index after each pair (for progress bars).

    Raises:
        CalibrationError: the board is found in no image at all (the message lists the files and says that no
            board of the given size was found).
    """
    dets_l: list[BoardDetection | None] = []
    dets_r: list[BoardDetection | None] = []
    for k, (pair, (left, right)) in enumerate(zip(pairs, images, strict=True)):
        dl = detect_board(left, board, config.detector, config.min_corners, config.refine)
        dr = detect_board(right, board, config.detector, config.min_corners, config.refine)
        logger.debug("%s: %s left / %s right corners", pair.name, len(dl) if dl else 0, len(dr) if dr else 0)
        dets_l.append(dl)
        dets_r.append(dr)
        if on_pair is not None:
            on_pair(k)
    if all(d is None for d in dets_l + dets_r):
        files = [p.name for pair in pairs for p in (pair.left, pair.right)]
        message = _no_board_message(board, files)
        if isinstance(board, ChessboardSpec):
            guess = suggest_chessboard_size([left for left, _ in images[:3]], board)
            if guess is not None:
                message += (
                    f"; a {guess[0]}x{guess[1]} chessboard was found: try --cols {guess[0]} --rows {guess[1]}"
                )
        raise CalibrationError(pairs[0].left.parent, message)
    return dets_l, dets_r


def note_missing_boards(
    result: StereoCalibrationResult,
    pairs: Sequence[ImagePair],
    dets_l: Sequence[BoardDetection | None],
    dets_r: Sequence[BoardDetection | None],
) -> StereoCalibrationResult:
    """The result with a leading warning naming the images without a board (unchanged when there are none).

    The warning is also logged, like the warnings of :func:`calibrate_from_detections`.
    """
    missing = [
        p.name
        for pair, dl, dr in zip(pairs, dets_l, dets_r, strict=True)
        for p, d in ((pair.left, dl), (pair.right, dr))
        if d is None
    ]
    if not missing:
        return result
    warning = f"board not found in {len(missing)} of {2 * len(pairs)} images: {', '.join(missing)}"
    logger.warning("%s", warning)
    return replace(result, warnings=(warning, *result.warnings))


def calibrate_folder(
    folder: str | Path,
    board: BoardSpec,
    config: CalibrationConfig = CalibrationConfig(),
    on_pair: Callable[[int, int], None] | None = None,
) -> StereoCalibrationResult:
    """Calibrate a stereo rig from a folder of board image pairs (the whole pipeline).

    Args:
        folder: the image folder (layouts in :func:`find_image_pairs`).
        board: the target.
        config: calibration settings.
        on_pair: progress callback ``(done, total)`` called after each pair is detected.

    Raises:
        InputError: bad folder, unpaired images, unreadable images or images of different sizes.
        CalibrationError: no board found, too few usable views, or calibration failure.
    """
    folder = Path(folder)
    pairs = find_image_pairs(folder)
    images, size = load_pairs(pairs)
    n = len(pairs)
    dets_l, dets_r = detect_pairs(
        pairs, images, board, config, None if on_pair is None else (lambda k: on_pair(k + 1, n))
    )
    result = calibrate_from_detections(
        [p.name for p in pairs], dets_l, dets_r, size, board, config, source=str(folder)
    )
    return note_missing_boards(result, pairs, dets_l, dets_r)


# ---------------------------------------------------------------------------------------------- plain recipe


def plain_opencv_calibration(
    images: Sequence[tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    board: ChessboardSpec,
    image_size: tuple[int, int],
) -> tuple[StereoRig | None, float, int]:
    """The textbook OpenCV recipe, kept as the reference that the report compares against.

    ``findChessboardCorners`` + ``cornerSubPix`` (11x11 window), ``calibrateCamera`` for each camera with
    default flags, then ``stereoCalibrate`` with ``CALIB_FIX_INTRINSIC``; pairs where either image fails are
    skipped; no outlier handling.

    Returns:
        ``(rig, stereo RMS in pixels, number of pairs used)``; ``(None, nan, n)`` when fewer than 3 pairs were
        detected or the rig is degenerate.
    """
    obj_pts = board.object_points().astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    objs, pl, pr = [], [], []
    for left, right in images:
        found = []
        for img in (left, right):
            ok, c = cv2.findChessboardCorners(img, (board.cols, board.rows))
            if not ok:
                break
            c = cv2.cornerSubPix(img, np.asarray(c, np.float32).reshape(-1, 1, 2), (11, 11), (-1, -1), crit)
            found.append(np.asarray(c, np.float32).reshape(-1, 2))
        if len(found) == 2:
            objs.append(obj_pts)
            pl.append(found[0])
            pr.append(found[1])
    if len(objs) < 3:
        return None, math.nan, len(objs)
    _, K1, D1, _, _ = cv2.calibrateCamera(objs, pl, image_size, None, None)
    _, K2, D2, _, _ = cv2.calibrateCamera(objs, pr, image_size, None, None)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(
        objs, pl, pr, K1, D1, K2, D2, image_size, flags=cv2.CALIB_FIX_INTRINSIC
    )
    try:
        rig = StereoRig(
            K1, np.ravel(D1), K2, np.ravel(D2), R, np.ravel(T), image_size, source="plain OpenCV recipe"
        )
        _ = rig.rectification
    except CalibrationError:
        return None, float(rms), len(objs)
    return rig, float(rms), len(objs)


def compare_with_plain(
    result: StereoCalibrationResult,
    images: Sequence[tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    dets_left: Sequence[BoardDetection | None],
    dets_right: Sequence[BoardDetection | None],
    names: Sequence[str],
) -> dict[str, float]:
    """Run :func:`plain_opencv_calibration` on the same images and measure both rigs on the same corners.

    The rectified epipolar error of both rigs is evaluated on this calibration's stereo-view corners (the same
    points for both), so the figures compare the rigs, not the detectors.

    Returns:
        ``plain_stereo_rms_px``, ``plain_pairs``, ``plain_epipolar_median_px``, ``plain_epipolar_p95_px``,
        ``epipolar_median_px``, ``epipolar_p95_px`` (ours on the same points); empty for ChArUco boards.
    """
    if not isinstance(result.board, ChessboardSpec):
        return {}
    rig, rms, n = plain_opencv_calibration(images, result.board, result.image_size)
    out: dict[str, float] = {"plain_stereo_rms_px": rms, "plain_pairs": float(n)}
    idx = {nm: i for i, nm in enumerate(names)}
    pl, pr = [], []
    for nm in result.stereo_views:
        dl, dr = dets_left[idx[nm]], dets_right[idx[nm]]
        if dl is not None and dr is not None:
            _, a, b = _common(dl, _match_chessboard_labelling(dl, dr))
            pl.append(a)
            pr.append(b)
    if rig is None or not pl:
        return out
    ours = rectified_epipolar_errors(result.rig, np.vstack(pl), np.vstack(pr))
    plain = rectified_epipolar_errors(rig, np.vstack(pl), np.vstack(pr))
    out.update(
        plain_epipolar_median_px=float(np.median(plain)),
        plain_epipolar_p95_px=float(np.percentile(plain, 95)),
        epipolar_median_px=float(np.median(ours)),
        epipolar_p95_px=float(np.percentile(ours, 95)),
    )
    return out


# ---------------------------------------------------------------------------------------------- report


def report_dict(
    result: StereoCalibrationResult, comparison: dict[str, float] | None = None
) -> dict[str, Any]:
    """The report as plain JSON-serialisable data (what ``report.json`` holds)."""
    rig = result.rig

    def cam(c: CameraCalibration) -> dict[str, Any]:
        return {
            "K": c.K.tolist(),
            "dist": c.dist.tolist(),
            "rms_px": c.rms_px,
            "per_view_rms_px": c.per_view_rms_px,
            "dropped_views": c.dropped_views,
            "std": c.std,
            "n_corners": c.n_corners,
        }

    def cov(c: Coverage) -> dict[str, Any]:
        return {
            "cell_fraction": c.cell_fraction,
            "hull_fraction": c.hull_fraction,
            "counts": c.counts.tolist(),
        }

    out: dict[str, Any] = {
        "board": {"kind": result.board.kind, "description": result.board.describe()},
        "config": {
            "model": result.config.model,
            "detector": result.config.detector,
            "refine": result.config.refine,
            "stereo_mode": result.config.stereo_mode,
            "outlier_factor": result.config.outlier_factor,
            "outlier_min_px": result.config.outlier_min_px,
        },
        "image_size": list(result.image_size),
        "detections": {k: list(v) for k, v in result.detections.items()},
        "left": cam(result.left),
        "right": cam(result.right),
        "stereo": {
            "rms_px": result.stereo_rms_px,
            "views": list(result.stereo_views),
            "per_view_rms_px": {k: list(v) for k, v in result.stereo_per_view_rms_px.items()},
            "dropped_views": result.stereo_dropped_views,
            "R": rig.R_right_left.tolist(),
            "T_m": rig.t_right_left_m.tolist(),
            "std_extrinsics": result.std_extrinsics,
        },
        "rectified": {
            "focal_px": rig.focal_px,
            "baseline_m": rig.baseline_m,
            "cx_px": rig.cx_px,
            "cy_px": rig.cy_px,
            "epipolar_median_px": result.epipolar_median_px,
            "epipolar_p95_px": result.epipolar_p95_px,
            "epipolar_per_view_px": result.epipolar_per_view_px,
        },
        "coverage": {
            "grid": list(result.config.coverage_grid),
            "left": cov(result.coverage_left),
            "right": cov(result.coverage_right),
        },
        "warnings": list(result.warnings),
    }
    if comparison:
        out["plain_opencv_comparison"] = comparison
    return out


def write_report(
    result: StereoCalibrationResult,
    out_dir: str | Path,
    comparison: dict[str, float] | None = None,
) -> list[Path]:
    """Write ``report.json``, ``coverage.png`` (corner heat map) and ``per_view_rms.png`` into ``out_dir``.

    Returns:
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    path = out / "report.json"
    path.write_text(json.dumps(report_dict(result, comparison), indent=2))
    written.append(path)

    w, h = result.image_size
    gx, gy = result.config.coverage_grid
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, side, pts, cov in (
        (axes[0], "left", result.corners_left, result.coverage_left),
        (axes[1], "right", result.corners_right, result.coverage_right),
    ):
        bins = (max(gx * 4, 8), max(gy * 4, 6))
        hist, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=bins, range=[[-0.5, w - 0.5], [-0.5, h - 0.5]])
        im = ax.imshow(hist.T, extent=(-0.5, w - 0.5, h - 0.5, -0.5), cmap="magma", interpolation="nearest")
        for i in range(1, gx):
            ax.axvline(i * w / gx - 0.5, color="cyan", lw=0.5, alpha=0.6)
        for j in range(1, gy):
            ax.axhline(j * h / gy - 0.5, color="cyan", lw=0.5, alpha=0.6)
        ax.set_title(f"{side}: cells {cov.cell_fraction:.0%}, hull {cov.hull_fraction:.0%}")
        ax.set_xlabel("x [px]")
        ax.set_ylabel("y [px]")
        fig.colorbar(im, ax=ax, label="corners per bin", shrink=0.8)
    fig.suptitle("corner coverage (grid = coverage check cells)")
    fig.tight_layout()
    path = out / "coverage.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(path)

    fig, ax = plt.subplots(figsize=(max(6, 0.45 * len(result.detections)), 3.8))
    names = list(result.detections)
    x = np.arange(len(names))
    lv = [result.left.per_view_rms_px.get(n, np.nan) for n in names]
    rv = [result.right.per_view_rms_px.get(n, np.nan) for n in names]
    sv = [
        math.sqrt(0.5 * (a * a + b * b)) if n in result.stereo_per_view_rms_px else np.nan
        for n in names
        for a, b in [result.stereo_per_view_rms_px.get(n, (np.nan, np.nan))]
    ]
    ax.bar(x - 0.27, lv, 0.27, label="left")
    ax.bar(x, rv, 0.27, label="right")
    ax.bar(x + 0.27, sv, 0.27, label="stereo")
    ax.set_xticks(x, names, rotation=60, fontsize=7)
    ax.set_ylabel("reprojection RMS [px]")
    ax.set_title("per-view RMS (missing bars: not found or dropped)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "per_view_rms.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(path)
    return written
