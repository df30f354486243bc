"""Stereo rig calibration from chessboard or ChArUco image pairs: the pipeline from detections to the rig.

The pipeline is plain calls chained in :func:`calibrate_folder`:

1. :func:`~vision_submaps.calibration.images.find_image_pairs` pairs the left and right images of a folder (three
   layouts, see ``docs/calibration.md``); :func:`~vision_submaps.calibration.images.load_pairs` reads them and
   checks that all have one size.
2. :func:`detect_pairs` finds the board corners in every image with
   :func:`~vision_submaps.calibration.boards.detect_board`; each corner carries an id so that the two images of
   a pair are matched by id.
3. :func:`calibrate_from_detections` calibrates each camera (``cv2.calibrateCameraExtended``) and then the pair
   (``cv2.stereoCalibrateExtended``) on the views where both cameras see enough common corners. Both steps run
   a robust loop that drops the worst view while its RMS is far above the median, and name the dropped views
   (``fits.py``).
4. The result carries the :class:`~vision_submaps.camera.rig.StereoRig`, per-view errors, the rectified epipolar error
   of the corners, corner coverage and parameter standard deviations (``quality.py``);
   :func:`~vision_submaps.calibration.report.write_report` writes ``report.json`` and PNG figures.

Frames and units: board points are in the board frame (metres, z = 0 on the board); ``R``/``T`` of the rig map
left-camera points into the right camera frame, ``p_right = R p_left + T``, with T in metres (the unit of the
square size given by the user).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vision_submaps.calibration.boards import (
    BoardDetection,
    BoardSpec,
    ChessboardSpec,
    common_corners,
    detect_board,
    match_chessboard_labelling,
    suggest_chessboard_size,
)
from vision_submaps.calibration.fits import (
    StereoCorners,
    calibrate_camera,
    calibrate_stereo,
    drop_outlier_corners,
    usable_view,
)
from vision_submaps.calibration.images import ImagePair, find_image_pairs, load_pairs
from vision_submaps.calibration.quality import coverage, rectified_epipolar_errors, stereo_extrinsic_std
from vision_submaps.calibration.types import (
    CalibrationConfig,
    CameraCalibration,
    Coverage,
    StereoCalibrationResult,
)
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import CalibrationError, ConfigError

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]


def _calibrate_cameras(
    names: list[str],
    dets_left: Sequence[BoardDetection | None],
    dets_right: Sequence[BoardDetection | None],
    image_size: tuple[int, int],
    config: CalibrationConfig,
    source: str,
    warnings: list[str],
) -> tuple[dict[str, CameraCalibration], dict[str, list[BoardDetection | None]]]:
    """Calibrate the left, then the right camera on its usable views, after dropping outlier corners.

    Appends a warning per camera that dropped outlier views.

    Returns:
        ``left``/``right`` -> the camera's calibration, and -> its detections without the outlier corners.
    """
    cams: dict[str, CameraCalibration] = {}
    cleaned: dict[str, list[BoardDetection | None]] = {}
    for side, dets in (("left", dets_left), ("right", dets_right)):
        idx = [i for i, d in enumerate(dets) if usable_view(d, config.min_corners)]
        if len(idx) < config.min_views:
            raise CalibrationError(
                source,
                f"only {len(idx)} usable {side} views (need at least {config.min_views}; a view needs "
                f"{config.min_corners} corners not on one line)",
            )
        if config.corner_outlier_factor > 0:
            dets = drop_outlier_corners(list(dets), idx, image_size, config, side)
            idx = [i for i in idx if usable_view(dets[i], config.min_corners)]
        cleaned[side] = list(dets)
        used = [d for d in (dets[i] for i in idx) if d is not None]
        cams[side] = calibrate_camera([names[i] for i in idx], used, image_size, config, side)
        if cams[side].dropped_views:
            warnings.append(
                f"{side} camera: dropped outlier views "
                + ", ".join(f"{n} ({e:.2f} px)" for n, e in cams[side].dropped_views.items())
            )
    return cams, cleaned


def _stereo_views(
    names: list[str],
    left: CameraCalibration,
    right: CameraCalibration,
    dets_left: Sequence[BoardDetection | None],
    dets_right: Sequence[BoardDetection | None],
    board: BoardSpec,
    config: CalibrationConfig,
    source: str,
) -> tuple[list[str], list[StereoCorners]]:
    """The views that both camera fits used and where both images see enough common corners (not on a line).

    Returns:
        The views' names and their (board points, left points, right points) of the common corners.
    """
    used_l, used_r = set(left.used_views), set(right.used_views)
    stereo_names: list[str] = []
    triples: list[StereoCorners] = []
    for i, name in enumerate(names):
        dl, dr = dets_left[i], dets_right[i]
        if name in used_l and name in used_r and dl is not None and dr is not None:
            if isinstance(board, ChessboardSpec):
                dr = match_chessboard_labelling(dl, dr)
            obj, il, ir = common_corners(dl, dr)
            if obj.shape[0] >= config.min_corners and usable_view(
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
    return stereo_names, triples


def _epipolar_errors(
    rig: StereoRig, views: Sequence[str], triples: Sequence[StereoCorners]
) -> tuple[Array, dict[str, float]]:
    """Rectified ``|y_left - y_right|`` of the common corners of the used stereo views, pixels.

    Returns:
        All the corners' errors concatenated, and view name -> median error of the view.
    """
    epi_all: list[Array] = []
    epi_view: dict[str, float] = {}
    for name, (_, il, ir) in zip(views, triples, strict=True):
        e = rectified_epipolar_errors(rig, il, ir)
        epi_all.append(e)
        epi_view[name] = float(np.median(e))
    return np.concatenate(epi_all), epi_view


def _used_corners(names: list[str], cal: CameraCalibration, dets: Sequence[BoardDetection | None]) -> Array:
    """(M, 2) all image corners of the views that the camera's final fit used, pixels."""
    idx_of = {n: i for i, n in enumerate(names)}
    pts = [dets[idx_of[n]].image_points_px for n in cal.used_views]  # type: ignore[union-attr]
    return np.vstack(pts) if pts else np.zeros((0, 2))


def _coverage_warning(side: str, cov: Coverage, config: CalibrationConfig) -> str | None:
    """The warning for weak corner coverage of one image, or ``None`` when the coverage is enough."""
    if cov.cell_fraction < config.min_coverage or cov.border_fraction < config.min_border_coverage:
        gx, gy = config.coverage_grid
        return (
            f"weak coverage of the {side} image: corners in {cov.cell_fraction:.0%} of the {gx}x{gy} grid cells "
            f"(want >= {config.min_coverage:.0%}) and {cov.border_fraction:.0%} of its border cells (want >= "
            f"{config.min_border_coverage:.0%}), convex hull {cov.hull_fraction:.0%} of the image; "
            "distortion towards the image borders is extrapolated — add views with the board near the "
            "edges and corners"
        )
    return None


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
    cams, cleaned = _calibrate_cameras(names, dets_left, dets_right, image_size, config, source, warnings)
    left, right = cams["left"], cams["right"]
    dets_left, dets_right = cleaned["left"], cleaned["right"]
    # Stereo views: both cameras calibrated with the view and enough common corners.
    stereo_names, triples = _stereo_views(names, left, right, dets_left, dets_right, board, config, source)
    fit = calibrate_stereo(stereo_names, triples, left, right, image_size, config, source)
    if fit.dropped:
        warnings.append(
            "stereo: dropped outlier views " + ", ".join(f"{n} ({e:.2f} px)" for n, e in fit.dropped.items())
        )
    rig = StereoRig(fit.K1, fit.D1, fit.K2, fit.D2, fit.R, fit.T, image_size, source=source)
    used_stereo = tuple(stereo_names[i] for i in fit.active)
    used_triples = [triples[i] for i in fit.active]
    epi, epi_view = _epipolar_errors(rig, used_stereo, used_triples)
    std_ext = stereo_extrinsic_std(
        [t[0] for t in used_triples],
        [t[1] for t in used_triples],
        [t[2] for t in used_triples],
        fit.opencv_cameras(),
        fit.R,
        fit.T,
        fit.rvecs,
        fit.tvecs,
    )
    # Coverage of the corners each camera's final fit used.
    pts_l, pts_r = _used_corners(names, left, dets_left), _used_corners(names, right, dets_right)
    cov_l = coverage(pts_l, image_size, config.coverage_grid)
    cov_r = coverage(pts_r, image_size, config.coverage_grid)
    for side, cov in (("left", cov_l), ("right", cov_r)):
        weak = _coverage_warning(side, cov, config)
        if weak is not None:
            warnings.append(weak)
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
        stereo_rms_px=fit.rms_px,
        stereo_per_view_rms_px={
            stereo_names[i]: (float(fit.per_view_rms_px[k, 0]), float(fit.per_view_rms_px[k, 1]))
            for k, i in enumerate(fit.active)
        },
        stereo_views=used_stereo,
        stereo_dropped_views=fit.dropped,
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
