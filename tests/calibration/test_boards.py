"""The calibration-board renderer: exact area sampling, true corner projections, poses, files."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from vision_submaps.calibration.boards import CharucoSpec, ChessboardSpec, detect_board
from vision_submaps.camera.opencv_yaml import read_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import ConfigError, OutputError
from vision_submaps.core.geometry import se3, so3_exp, so3_log
from vision_submaps.synthetic.board_render import project_board
from vision_submaps.synthetic.boards import (
    BoardRenderConfig,
    BoardSet,
    board_test_rig,
    render_board_set,
    render_pair,
    write_board_set,
)

CHESS = ChessboardSpec(9, 6, 0.03)
CHARUCO = CharucoSpec(7, 5, 0.04, 0.028, "DICT_5X5_100")


@pytest.fixture(scope="module")
def chess_set() -> BoardSet:
    return render_board_set(CHESS, config=BoardRenderConfig(n_pairs=6, seed=11))


@pytest.fixture(scope="module")
def charuco_set() -> BoardSet:
    return render_board_set(CHARUCO, config=BoardRenderConfig(n_pairs=6, seed=12, partial_fraction=0.34))


def _pinhole_rig() -> StereoRig:
    K = np.array([[520.0, 0.0, 322.5], [0.0, 520.0, 236.8], [0.0, 0.0, 1.0]])
    return StereoRig(K, np.zeros(5), K, np.zeros(5), np.eye(3), np.array([-0.1, 0.0, 0.0]), (640, 480))


@pytest.mark.parametrize("edge_phase", [0.0, 0.25, 0.6])
def test_render_is_exact_area_sampling(edge_phase: float) -> None:
    """A fronto-parallel board edge at a known sub-pixel position gives exactly the covered pixel fraction."""
    rig = _pinhole_rig()
    f, depth = 520.0, 0.6
    obj = CHESS.object_points()
    # Put corner 0 (a vertical square edge through it) at x = 218.5 + edge_phase in the left image.
    x0 = 218.5 + edge_phase
    tx = (x0 - rig.K_left[0, 2]) * depth / f
    ty = (150.0 - rig.K_left[1, 2]) * depth / f
    T = se3(np.eye(3), [tx, ty, depth])
    cfg = BoardRenderConfig(noise_sigma=0.0, blur_sigma_px=0.0, supersample=4)
    pair = render_pair(CHESS, rig, T, cfg, levels=(0.0, 200.0, 120.0, 0.0))
    assert pair.corners_left_px[0] == pytest.approx([x0, 150.0], abs=1e-9)
    square_px = f * CHESS.square_m / depth  # 26 px
    row = int(round(150.0 + square_px / 2))  # middle of the square below corner 0: white left of the edge
    assert float(obj[0, 0]) == 0.0
    ix = int(math.floor(x0 + 0.5))  # the pixel whose footprint [ix-0.5, ix+0.5] holds the edge
    white_fraction = x0 - (ix - 0.5)
    values = pair.left[row, ix - 2 : ix + 3].astype(float)
    expected = [200.0, 200.0, round(200.0 * white_fraction), 0.0, 0.0]
    if white_fraction == 0.0:
        expected = [200.0, 200.0, 0.0, 0.0, 0.0]
    assert values.tolist() == pytest.approx(expected, abs=1.0)


def test_true_corners_follow_the_rig_model(chess_set: BoardSet) -> None:
    """corners_*_px are OpenCV projections of the board through the true rig (independent recomputation)."""
    rig = chess_set.rig
    obj = CHESS.object_points()
    for pair in chess_set.pairs:
        T = pair.T_left_board
        uv_l, _ = cv2.projectPoints(obj, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], rig.K_left, rig.dist_left)
        p_right = (obj @ T[:3, :3].T + T[:3, 3]) @ rig.R_right_left.T + rig.t_right_left_m
        uv_r, _ = cv2.projectPoints(p_right, np.zeros(3), np.zeros(3), rig.K_right, rig.dist_right)
        np.testing.assert_allclose(pair.corners_left_px, uv_l.reshape(-1, 2), atol=1e-9)
        np.testing.assert_allclose(pair.corners_right_px, uv_r.reshape(-1, 2), atol=1e-9)
        assert pair.left.shape == (480, 640) and pair.left.dtype == np.uint8


def test_poses_are_varied_and_cover_the_image(chess_set: BoardSet) -> None:
    tilts = []
    for pair in chess_set.pairs:
        R = pair.T_left_board[:3, :3]
        # Tilt: angle between the board normal and the ray to the board centre.
        centre = pair.T_left_board[:3, :3] @ np.array([0.12, 0.075, 0.0]) + pair.T_left_board[:3, 3]
        cos_t = abs(R[:, 2] @ centre) / np.linalg.norm(centre)
        tilts.append(math.degrees(math.acos(min(cos_t, 1.0))))
    assert max(tilts) > 25.0
    assert max(tilts) < 50.0 + 35.0  # board tilt (<= 45) plus the off-axis angle of the view ray (<= ~40)
    pts = np.vstack([p.corners_left_px for p in chess_set.pairs])
    cells = set(zip((pts[:, 0] * 8 // 640).astype(int), (pts[:, 1] * 6 // 480).astype(int), strict=True))
    assert len(cells) / 48 >= 0.6  # six views already cover most of an 8x6 grid


def test_chessboard_corners_match_truth(chess_set: BoardSet) -> None:
    """The default detector (classic + saddle refinement) finds the rendered corners within 0.1 px."""
    errors = []
    for pair in chess_set.pairs:
        for img, truth in ((pair.left, pair.corners_left_px), (pair.right, pair.corners_right_px)):
            det = detect_board(img, CHESS)
            assert det is not None
            errors.append(np.linalg.norm(det.image_points_px - truth[det.ids], axis=1))
    e = np.concatenate(errors)
    assert e.size == 12 * CHESS.n_corners
    assert float(np.median(e)) < 0.04
    assert float(e.max()) < 0.1


def test_charuco_corners_match_truth_with_partial_views(charuco_set: BoardSet) -> None:
    assert sum(p.partial for p in charuco_set.pairs) == 2
    errors = []
    n_partial_corners = 0
    for pair in charuco_set.pairs:
        if pair.partial:
            assert np.isnan(pair.corners_left_px[:, 0]).any()
        for img, truth in ((pair.left, pair.corners_left_px), (pair.right, pair.corners_right_px)):
            det = detect_board(img, CHARUCO)
            if det is None:
                continue
            assert np.all(np.isfinite(truth[det.ids]))  # only visible corners are reported
            if pair.partial:
                n_partial_corners += len(det)
            errors.append(np.linalg.norm(det.image_points_px - truth[det.ids], axis=1))
    e = np.concatenate(errors)
    assert n_partial_corners > 0
    assert e.size > 100
    assert float(np.median(e)) < 0.05
    assert float(np.percentile(e, 95)) < 0.1


def test_rendering_is_deterministic() -> None:
    cfg = BoardRenderConfig(n_pairs=1, seed=5)
    a = render_board_set(CHESS, config=cfg)
    b = render_board_set(CHESS, config=cfg)
    np.testing.assert_array_equal(a.pairs[0].left, b.pairs[0].left)
    np.testing.assert_array_equal(a.pairs[0].T_left_board, b.pairs[0].T_left_board)
    c = render_board_set(CHESS, config=BoardRenderConfig(n_pairs=1, seed=6))
    assert not np.array_equal(a.pairs[0].T_left_board, c.pairs[0].T_left_board)


def test_project_board_marks_invisible_points() -> None:
    rig = board_test_rig()
    T = se3(so3_exp([0.0, 0.0, 0.0]), [0.0, 0.0, 0.5])
    pts = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # centre, far outside, behind
    uv = project_board(T, pts, rig.K_left, rig.dist_left, rig.image_size)
    assert np.all(np.isfinite(uv[0]))
    assert np.all(np.isnan(uv[1])) and np.all(np.isnan(uv[2]))
    assert so3_log(np.eye(3)) == pytest.approx([0.0, 0.0, 0.0])


def test_write_board_set(tmp_path: Path, charuco_set: BoardSet) -> None:
    files = write_board_set(charuco_set, tmp_path)
    assert (tmp_path / "left01.png").is_file() and (tmp_path / "right06.png").is_file()
    assert len(files) == 2 * 6 + 2
    truth = read_rig(tmp_path / "truth.yaml")
    assert truth.allclose(charuco_set.rig, atol=1e-9)
    np.testing.assert_array_equal(
        cv2.imread(str(tmp_path / "left03.png"), cv2.IMREAD_GRAYSCALE), charuco_set.pairs[2].left
    )
    corners = np.load(tmp_path / "truth_corners.npz")
    np.testing.assert_array_equal(corners["right_02"], charuco_set.pairs[1].corners_right_px)
    with pytest.raises(OutputError, match="already holds board images"):
        write_board_set(charuco_set, tmp_path)


def test_bad_render_config() -> None:
    with pytest.raises(ConfigError, match="n_pairs"):
        BoardRenderConfig(n_pairs=0)
    with pytest.raises(ConfigError, match="max_tilt_deg"):
        BoardRenderConfig(max_tilt_deg=85.0)
