"""Stereo calibration: accuracy on rendered boards with known truth, real sample sets, bad input, CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from tests.conftest import shared_data
from vision_submaps.calibration import (
    BoardDetection,
    CalibrationConfig,
    CharucoSpec,
    ChessboardSpec,
    ImagePair,
    StereoCalibrationResult,
    calibrate_folder,
    calibrate_from_detections,
    compare_with_plain,
    detect_board,
    detect_pairs,
    find_image_pairs,
    load_pairs,
    note_missing_boards,
    rectified_epipolar_errors,
    write_report,
)
from vision_submaps.camera.opencv_yaml import read_rig, write_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.cli import app
from vision_submaps.core.errors import CalibrationError, ConfigError, InputError
from vision_submaps.core.geometry import so3_log
from vision_submaps.synthetic.boards import BoardRenderConfig, BoardSet, render_board_set, write_board_set

CHESS = ChessboardSpec(9, 6, 0.03)
CHARUCO = CharucoSpec(11, 8, 0.03, 0.022, "DICT_5X5_100")  # 70 corners
# A ChArUco board is identified corner by corner, so views may run off the image: 40 % of the views straddle an
# image edge or corner, the others show the whole board (it must fill half the image width or more so that
# the markers stay decodable).
CHARUCO_RENDER = BoardRenderConfig(
    n_pairs=24, seed=1, partial_fraction=0.4, min_width_fraction=0.45, max_width_fraction=0.95
)


@pytest.fixture(scope="module")
def chess_set() -> BoardSet:
    return render_board_set(CHESS, config=BoardRenderConfig(n_pairs=15, seed=1))


@pytest.fixture(scope="module")
def charuco_set() -> BoardSet:
    return render_board_set(CHARUCO, config=CHARUCO_RENDER)


def _detect(
    board_set: BoardSet,
) -> tuple[list[str], list[BoardDetection | None], list[BoardDetection | None]]:
    names = [p.name for p in board_set.pairs]
    return (
        names,
        [detect_board(p.left, board_set.board) for p in board_set.pairs],
        [detect_board(p.right, board_set.board) for p in board_set.pairs],
    )


@pytest.fixture(scope="module")
def chess_detections(
    chess_set: BoardSet,
) -> tuple[list[str], list[BoardDetection | None], list[BoardDetection | None]]:
    return _detect(chess_set)


@pytest.fixture(scope="module")
def chess_result(chess_set: BoardSet, chess_detections) -> StereoCalibrationResult:  # type: ignore[no-untyped-def]
    names, dl, dr = chess_detections
    return calibrate_from_detections(names, dl, dr, chess_set.rig.image_size, CHESS)


@pytest.fixture(scope="module")
def charuco_result(charuco_set: BoardSet) -> StereoCalibrationResult:
    names, dl, dr = _detect(charuco_set)
    return calibrate_from_detections(names, dl, dr, charuco_set.rig.image_size, CHARUCO)


def _model_error_px(K_true, d_true, K_est, d_est, size, hull_points) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    """Max over a 33x25 pixel grid of |project_est(unproject_true(u)) - u|: over the whole image and inside the
    convex hull of the calibration corners (where the data constrains the lens), and the hull's image fraction."""
    w, h = size
    grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 33), np.linspace(0, h - 1, 25)), -1).reshape(-1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rays = cv2.undistortPoints(grid.reshape(-1, 1, 2), K_true, d_true, criteria=crit).reshape(-1, 2)
    pts = np.column_stack([rays, np.ones(len(rays))])
    back, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K_est, d_est)
    err = np.linalg.norm(back.reshape(-1, 2) - grid, axis=1)
    hull = cv2.convexHull(hull_points.astype(np.float32))
    inside = np.array([cv2.pointPolygonTest(hull, (float(x), float(y)), False) >= 0 for x, y in grid])
    return float(err.max()), float(err[inside].max()), float(cv2.contourArea(hull)) / (w * h)


def _check_against_truth(
    result: StereoCalibrationResult,
    truth: StereoRig,
    model_tol_px: float = 0.2,
    full_tol_px: float = 2.5,
    min_hull_fraction: float = 0.6,
) -> None:
    rig = result.rig
    for K_est, K_true in ((rig.K_left, truth.K_left), (rig.K_right, truth.K_right)):
        for idx in ((0, 0), (1, 1), (0, 2), (1, 2)):  # fx, fy, cx, cy within 0.5 %
            assert K_est[idx] == pytest.approx(K_true[idx], rel=5e-3)
    baseline_true = float(np.linalg.norm(truth.t_right_left_m))
    assert float(np.linalg.norm(rig.t_right_left_m)) == pytest.approx(baseline_true, rel=5e-3)
    assert rig.baseline_m == pytest.approx(truth.baseline_m, rel=5e-3)
    angle_deg = np.degrees(np.linalg.norm(so3_log(rig.R_right_left @ truth.R_right_left.T)))
    assert angle_deg < 0.05
    for side, K_t, d_t, K_e, d_e, pts in (
        ("left", truth.K_left, truth.dist_left, rig.K_left, rig.dist_left, result.corners_left),
        ("right", truth.K_right, truth.dist_right, rig.K_right, rig.dist_right, result.corners_right),
    ):
        full, covered, hull_fraction = _model_error_px(K_t, d_t, K_e, d_e, truth.image_size, pts)
        assert hull_fraction >= min_hull_fraction, f"{side}: corners' hull covers {hull_fraction:.0%}"
        assert covered < model_tol_px, f"{side}: model error {covered:.3f} px inside the corners' hull"
        assert full < full_tol_px, f"{side}: model error {full:.3f} px over the whole image"
    # Sub-pixel residuals on rendered boards, and a finite uncertainty of the baseline.
    assert result.stereo_rms_px < 0.1
    assert 0 < result.std_extrinsics["baseline_m"] < 1e-3
    assert result.epipolar_median_px < 0.05


def test_chessboard_calibration_recovers_the_true_rig(
    chess_set: BoardSet, chess_result: StereoCalibrationResult
) -> None:
    _check_against_truth(chess_result, chess_set.rig)
    assert len(chess_result.stereo_views) == 15
    assert not chess_result.warnings


def test_charuco_calibration_recovers_the_true_rig(
    charuco_set: BoardSet, charuco_result: StereoCalibrationResult
) -> None:
    # Views running off the image edges and corners put corners within a few pixels of the border, so the
    # corners' hull covers > 85 % of the image and the lens is recovered to 0.2 px over the whole image.
    _check_against_truth(
        charuco_result, charuco_set.rig, model_tol_px=0.2, full_tol_px=0.2, min_hull_fraction=0.85
    )
    # The partial views (board partly out of the image) are used.
    partial = [p.name for p in charuco_set.pairs if p.partial]
    used = set(charuco_result.left.used_views) | set(charuco_result.right.used_views)
    assert partial and any(n in used for n in partial)


def test_intrinsic_std_is_consistent_with_the_error(
    chess_set: BoardSet, chess_result: StereoCalibrationResult
) -> None:
    truth = chess_set.rig
    for cam, K in ((chess_result.left, truth.K_left), (chess_result.right, truth.K_right)):
        for name, idx in (("fx", (0, 0)), ("fy", (1, 1)), ("cx", (0, 2)), ("cy", (1, 2))):
            std = cam.std[name]
            assert 0 < std < 1.0
            assert abs(cam.K[idx] - K[idx]) < 6 * std + 0.3  # stereo refinement moves K a little from mono


def test_outlier_view_is_dropped_and_named(chess_set: BoardSet, chess_detections) -> None:  # type: ignore[no-untyped-def]
    names, dl, dr = chess_detections
    rng = np.random.default_rng(3)
    bad = dl[4]
    assert bad is not None
    corrupted = BoardDetection(
        bad.ids, bad.image_points_px + rng.normal(0, 3.0, bad.image_points_px.shape), bad.object_points_m
    )
    dl = list(dl)
    dl[4] = corrupted
    result = calibrate_from_detections(names, dl, dr, chess_set.rig.image_size, CHESS)
    assert list(result.left.dropped_views) == [names[4]]
    assert names[4] not in result.stereo_views
    assert any(names[4] in w and "outlier" in w for w in result.warnings)
    _check_against_truth(result, chess_set.rig)


def test_fix_intrinsic_mode_and_models(chess_set: BoardSet, chess_detections) -> None:  # type: ignore[no-untyped-def]
    names, dl, dr = chess_detections
    size = chess_set.rig.image_size
    fixed = calibrate_from_detections(names, dl, dr, size, CHESS, CalibrationConfig(stereo_mode="fix"))
    np.testing.assert_array_equal(fixed.rig.K_left, fixed.left.K)  # intrinsics kept from the mono step
    assert fixed.rig.baseline_m == pytest.approx(chess_set.rig.baseline_m, rel=5e-3)
    r4 = calibrate_from_detections(names, dl, dr, size, CHESS, CalibrationConfig(model="radtan4"))
    assert r4.rig.dist_left.size == 4
    rat = calibrate_from_detections(names, dl, dr, size, CHESS, CalibrationConfig(model="rational"))
    assert rat.rig.dist_left.size == 8
    with pytest.raises(ConfigError, match="unknown distortion model"):
        CalibrationConfig(model="fisheye")


def test_rig_file_round_trip_and_rectification(
    tmp_path: Path, chess_set: BoardSet, chess_result: StereoCalibrationResult
) -> None:
    path = write_rig(tmp_path / "rig.yaml", chess_result.rig)
    rig = read_rig(path)
    assert rig.allclose(chess_result.rig, atol=1e-12)
    assert not rig.is_rectified
    pair = chess_set.pairs[0]
    left_r, right_r = rig.rectify_pair(pair.left, pair.right)
    assert left_r.shape == pair.left.shape and right_r.shape == pair.right.shape
    # True corners, rectified with the calibrated rig, lie on the same rows.
    dy = np.concatenate(
        [rectified_epipolar_errors(rig, p.corners_left_px, p.corners_right_px) for p in chess_set.pairs]
    )
    assert float(np.median(dy)) < 0.05 and float(np.percentile(dy, 95)) < 0.15
    # And the rectified images agree: corners found in the rectified pair share rows.
    dl, dr = detect_board(left_r, CHESS), detect_board(right_r, CHESS)
    assert dl is not None and dr is not None
    assert float(np.median(np.abs(dl.image_points_px[:, 1] - dr.image_points_px[:, 1]))) < 0.1


def test_report_files(tmp_path: Path, chess_result: StereoCalibrationResult) -> None:
    files = write_report(chess_result, tmp_path / "report")
    assert {f.name for f in files} == {"report.json", "coverage.png", "per_view_rms.png"}
    data = json.loads((tmp_path / "report" / "report.json").read_text())
    assert data["stereo"]["rms_px"] == pytest.approx(chess_result.stereo_rms_px)
    assert data["rectified"]["baseline_m"] == pytest.approx(chess_result.rig.baseline_m)
    assert set(data["left"]["per_view_rms_px"]) == set(chess_result.left.used_views)
    assert data["coverage"]["left"]["cell_fraction"] >= 0.7
    assert cv2.imread(str(tmp_path / "report" / "coverage.png")) is not None


# ---------------------------------------------------------------------------------------------- real sets


def test_opencv_sample_set() -> None:
    folder = shared_data("calib", "opencv_sample_9x6")
    result = calibrate_folder(folder, ChessboardSpec(9, 6, 0.025))
    assert len(result.detections) == 13
    assert all(nl == 54 and nr == 54 for nl, nr in result.detections.values())  # all 13 pairs detected
    assert len(result.stereo_views) == 13
    assert result.stereo_rms_px < 0.5
    assert result.epipolar_median_px < 0.3
    assert not any("weak coverage" in w for w in result.warnings)
    # At least as good as the plain OpenCV recipe on the same corners.
    pairs = find_image_pairs(folder)
    images, _ = load_pairs(pairs)
    dl, dr = detect_pairs(pairs, images, result.board)
    cmp = compare_with_plain(result, images, dl, dr, [p.name for p in pairs])
    assert cmp["plain_pairs"] == 13
    assert result.stereo_rms_px <= cmp["plain_stereo_rms_px"]
    assert cmp["epipolar_median_px"] <= cmp["plain_epipolar_median_px"]


def test_mrpt_sample_set_warns_about_coverage() -> None:
    folder = shared_data("calib", "mrpt_sample_9x6")
    result = calibrate_folder(folder, ChessboardSpec(9, 6, 0.025))
    assert len(result.stereo_views) == 4
    assert result.stereo_rms_px < 0.5
    assert any("weak coverage" in w for w in result.warnings)
    assert any("only 4 stereo views" in w for w in result.warnings)


# ---------------------------------------------------------------------------------------------- bad input


def _write_pairs(folder: Path, board_set: BoardSet, n: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for p in board_set.pairs[:n]:
        cv2.imwrite(str(folder / f"left{p.name}.png"), p.left)
        cv2.imwrite(str(folder / f"right{p.name}.png"), p.right)


def test_no_board_in_any_image(tmp_path: Path) -> None:
    for i in range(3):
        img = np.full((120, 160), 128, np.uint8)
        cv2.imwrite(str(tmp_path / f"left{i:02d}.png"), img)
        cv2.imwrite(str(tmp_path / f"right{i:02d}.png"), img)
    with pytest.raises(CalibrationError, match="no 9x6 chessboard") as exc:
        calibrate_folder(tmp_path, CHESS)
    assert "left00.png" in str(exc.value) and "right02.png" in str(exc.value)


def test_wrong_board_size(tmp_path: Path, chess_set: BoardSet) -> None:
    _write_pairs(tmp_path, chess_set, 3)
    # The squares were counted instead of the inner corners: the message says so and names the size found.
    with pytest.raises(
        CalibrationError, match="no 10x7 chessboard .inner corners. was found in any image"
    ) as exc:
        calibrate_folder(tmp_path, ChessboardSpec(10, 7, 0.03))
    assert "a 9x6 chessboard was found: try --cols 9 --rows 6" in str(exc.value)


def test_unpaired_images(tmp_path: Path, chess_set: BoardSet) -> None:
    _write_pairs(tmp_path, chess_set, 3)
    (tmp_path / "right03.png").unlink()
    with pytest.raises(InputError, match="left images without a right partner: left03.png"):
        find_image_pairs(tmp_path)


def test_images_of_different_sizes(tmp_path: Path, chess_set: BoardSet) -> None:
    _write_pairs(tmp_path, chess_set, 3)
    cv2.imwrite(str(tmp_path / "right02.png"), cv2.resize(chess_set.pairs[1].right, (320, 240)))
    with pytest.raises(InputError, match="different sizes.*320x240: right02.png"):
        load_pairs(find_image_pairs(tmp_path))


def test_too_few_views(tmp_path: Path, chess_set: BoardSet, chess_detections) -> None:  # type: ignore[no-untyped-def]
    _write_pairs(tmp_path, chess_set, 2)
    with pytest.raises(CalibrationError, match="only 2 usable left views"):
        calibrate_folder(tmp_path, CHESS)
    names, dl, dr = chess_detections
    few = calibrate_from_detections(names[:5], dl[:5], dr[:5], chess_set.rig.image_size, CHESS)
    assert any("only 5 stereo views" in w for w in few.warnings)


def test_folder_layouts(tmp_path: Path, chess_set: BoardSet) -> None:
    a = tmp_path / "subfolders"
    (a / "left").mkdir(parents=True)
    (a / "right").mkdir()
    b = tmp_path / "suffix"
    b.mkdir()
    for p in chess_set.pairs[:3]:
        cv2.imwrite(str(a / "left" / f"{p.name}.png"), p.left)
        cv2.imwrite(str(a / "right" / f"{p.name}.png"), p.right)
        cv2.imwrite(str(b / f"img{p.name}_left.jpg"), p.left)
        cv2.imwrite(str(b / f"img{p.name}_right.jpg"), p.right)
    for folder, suffix in ((a, ".png"), (b, ".jpg")):
        pairs = find_image_pairs(folder)
        assert [p.name for p in pairs] == ["01", "02", "03"] if folder == a else ["img01", "img02", "img03"]
        assert all(
            p.left.suffix == suffix and "left" in str(p.left) and "right" in str(p.right) for p in pairs
        )
    c = tmp_path / "unnamed"
    c.mkdir()
    cv2.imwrite(str(c / "a.png"), chess_set.pairs[0].left)
    with pytest.raises(InputError, match="no image names say left or right"):
        find_image_pairs(c)
    with pytest.raises(InputError, match="not found"):
        find_image_pairs(tmp_path / "missing")


def test_charuco_config_errors() -> None:
    with pytest.raises(ConfigError, match="marker size"):
        CharucoSpec(7, 5, 0.04, 0.05)
    with pytest.raises(ConfigError, match="unknown ArUco dictionary"):
        CharucoSpec(7, 5, 0.04, 0.03, "DICT_NOPE")
    with pytest.raises(ConfigError, match="has only 50"):
        CharucoSpec(12, 10, 0.04, 0.03, "DICT_4X4_50")


# ---------------------------------------------------------------------------------------------- CLI


def test_cli_generate_boards_and_calibrate(tmp_path: Path, chess_set: BoardSet) -> None:
    runner = CliRunner()
    boards = tmp_path / "boards"
    # Reuse the rendered set for the calibration (fast) and check generate-boards on two pairs.
    write_board_set(replace(chess_set, pairs=chess_set.pairs[:12]), boards)
    gen = runner.invoke(
        app, ["generate-boards", "--board", "charuco", "--out", str(tmp_path / "gen"), "--pairs", "2"]
    )
    assert gen.exit_code == 0, gen.output
    assert (tmp_path / "gen" / "left02.png").is_file()
    assert read_rig(tmp_path / "gen" / "truth.yaml").image_size == (640, 480)
    out = tmp_path / "rig.yaml"
    args = [
        "calibrate",
        str(boards),
        "--board",
        "chessboard",
        "--cols",
        "9",
        "--rows",
        "6",
        "--square-m",
        "0.03",
        "--out",
        str(out),
        "--compare-opencv",
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    rig = read_rig(out)
    assert rig.baseline_m == pytest.approx(chess_set.rig.baseline_m, rel=5e-3)
    report = json.loads((tmp_path / "rig_report" / "report.json").read_text())
    assert "plain_opencv_comparison" in report
    assert "stereo RMS" in res.output
    again = runner.invoke(app, args)
    assert again.exit_code == 1 and "exists" in again.output
    bad = runner.invoke(
        app,
        [
            "calibrate",
            str(tmp_path / "nope"),
            "--cols",
            "9",
            "--rows",
            "6",
            "--square-m",
            "0.03",
            "--out",
            str(tmp_path / "x.yaml"),
        ],
    )
    assert bad.exit_code == 1 and "not found" in bad.output


def test_calibrated_rig_file_drives_rectify_and_run(
    tmp_path: Path, charuco_set: BoardSet, charuco_result: StereoCalibrationResult
) -> None:
    """Rendered raw pairs -> calibrate -> rig.yaml -> raw sequence -> rectify -> run, with no editing."""
    from vision_submaps.camera.rig import row_misalignment_px
    from vision_submaps.datasets import SequenceWriter, open_sequence

    runner = CliRunner()
    boards = tmp_path / "boards"
    write_board_set(charuco_set, boards)
    rig_file = tmp_path / "rig.yaml"
    b = CHARUCO
    res = runner.invoke(
        app,
        [
            "calibrate",
            str(boards),
            "--board",
            "charuco",
            "--squares-x",
            str(b.squares_x),
            "--squares-y",
            str(b.squares_y),
            "--square-m",
            str(b.square_m),
            "--marker-m",
            str(b.marker_m),
            "--dictionary",
            b.dictionary,
            "--out",
            str(rig_file),
        ],
    )
    assert res.exit_code == 0, res.output
    raw_rig = read_rig(rig_file)
    assert raw_rig.allclose(charuco_result.rig, atol=1e-6)  # the CLI runs the same calibration
    # A raw (distorted, unrectified) sequence in the project layout whose rig.yaml is the calibrate output.
    raw_seq = tmp_path / "raw_seq"
    writer = SequenceWriter(raw_seq, raw_rig, name="boards", rate_hz=10.0)
    frames = [p for p in charuco_set.pairs if not p.partial][:4]
    for k, p in enumerate(frames):
        writer.add(0.1 * k, p.left, p.right)
    writer.close()
    (raw_seq / "rig.yaml").write_bytes(rig_file.read_bytes())  # the file exactly as calibrate wrote it
    # Raw pairs are not row-aligned (1.4° misalignment, distortion) ...
    raw_dy, _ = row_misalignment_px(frames[0].left, frames[0].right)
    assert raw_dy > 1.0
    rect_seq = tmp_path / "rect_seq"
    res = runner.invoke(app, ["rectify", str(raw_seq), "--out", str(rect_seq)])
    assert res.exit_code == 0, res.output
    seq = open_sequence(rect_seq)
    assert seq.rig.is_rectified and len(seq) == len(frames)
    assert seq.rig.baseline_m == pytest.approx(charuco_set.rig.baseline_m, rel=5e-3)
    # ... the rectified ones are. row_misalignment_px matches ORB features, which a repetitive board can fool
    # on single frames (up to 1.4 px with the true rig), hence its median over the frames; the board corners
    # found in each rectified pair give the exact figure.
    dys = []
    for frame in seq:
        dy, n = row_misalignment_px(frame.left, frame.right)
        assert n >= 20
        dys.append(dy)
        dl, dr = detect_board(frame.left, CHARUCO), detect_board(frame.right, CHARUCO)
        assert dl is not None and dr is not None
        _, il, ir = np.intersect1d(dl.ids, dr.ids, return_indices=True)
        dy_corners = np.abs(dl.image_points_px[il, 1] - dr.image_points_px[ir, 1])
        assert float(np.median(dy_corners)) < 0.1, f"frame {frame.index}: corner rows differ"
    assert float(np.median(dys)) < 0.5, f"rows misaligned: {dys}"
    results = tmp_path / "results"
    res = runner.invoke(
        app,
        ["run", str(rect_seq), "--out", str(results), "--max-frames", "3", "--set", "run.checkpoint_every=0"],
    )
    assert res.exit_code == 0, res.output
    assert (results / "frames.csv").is_file()


def test_images_without_a_board_are_noted_once(
    chess_result: StereoCalibrationResult,
    chess_detections,  # type: ignore[no-untyped-def]
    caplog: pytest.LogCaptureFixture,
) -> None:
    names, dl, dr = chess_detections
    pairs = [ImagePair(n, Path(f"left{n}.png"), Path(f"right{n}.png")) for n in names]
    dl, dr = list(dl), list(dr)
    dl[2] = dr[5] = None
    with caplog.at_level("WARNING", logger="vision_submaps.calibration.solve"):
        noted = note_missing_boards(chess_result, pairs, dl, dr)
    expected = f"board not found in 2 of {2 * len(pairs)} images: left{names[2]}.png, right{names[5]}.png"
    assert noted.warnings[0] == expected and noted.warnings[1:] == chess_result.warnings
    assert [r.getMessage() for r in caplog.records if "board not found" in r.getMessage()] == [expected]
    assert note_missing_boards(chess_result, pairs, *chess_detections[1:]) is chess_result
