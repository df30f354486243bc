"""Sequence readers: layout detection, pairing, ground truth, rectified copies and bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.conftest import shared_data
from vision_submaps.camera.rig import StereoRig, row_misalignment_px
from vision_submaps.core.errors import InputError, OutputError, SequenceError
from vision_submaps.core.formats import write_tum
from vision_submaps.core.geometry import se3, so3_exp
from vision_submaps.datasets import SequenceWriter, open_sequence


def textured(seed: int, size: tuple[int, int] = (160, 120)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 255, (size[1] // 8, size[0] // 8), dtype=np.uint8)
    return cv2.resize(img, size, interpolation=cv2.INTER_NEAREST)


def make_project_sequence(root: Path, n: int = 5, with_gt: bool = True) -> Path:
    rig = StereoRig.rectified(160, 120, 100.0, 0.1)
    with SequenceWriter(root, rig, name="tiny", rate_hz=10.0) as w:
        for k in range(n):
            w.add(0.1 * k, textured(k), textured(k + 100))
        if with_gt:
            (w.root / "groundtruth").mkdir()
            poses = [se3(so3_exp([0, 0.01 * k, 0]), [0.05 * k, 0, 0]) for k in range(n)]
            write_tum(w.root / "groundtruth" / "poses.tum", [0.1 * k for k in range(n)], poses)
    return root


def test_project_layout_round_trip(tmp_path: Path) -> None:
    seq = open_sequence(make_project_sequence(tmp_path / "seq"))
    assert seq.layout == "vision_submaps" and len(seq) == 5
    assert seq.rate_hz == pytest.approx(10.0)
    frames = list(seq)
    assert [f.index for f in frames] == list(range(5))
    assert np.array_equal(frames[3].left, textured(3)) and np.array_equal(frames[3].right, textured(103))
    assert seq.groundtruth is not None
    assert np.allclose(seq.groundtruth.T_world_cam[4][:3, 3], [0.2, 0, 0])


def test_writer_refuses_existing_folder(tmp_path: Path) -> None:
    make_project_sequence(tmp_path / "seq")
    with pytest.raises(OutputError, match="exists"):
        SequenceWriter(tmp_path / "seq", StereoRig.rectified(160, 120, 100.0, 0.1))


def test_missing_and_unknown(tmp_path: Path) -> None:
    with pytest.raises(SequenceError, match="not found"):
        open_sequence(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SequenceError, match="unknown sequence layout.*EuRoC.*KITTI.*vision_submaps"):
        open_sequence(tmp_path / "empty")


def test_missing_listed_images_are_counted_and_skipped(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = make_project_sequence(tmp_path / "seq")
    (root / "left" / "000001.png").unlink()
    (root / "right" / "000003.png").unlink()
    seq = open_sequence(root)
    assert len(seq) == 3
    assert "2 listed image file(s) do not exist" in caplog.text
    for p in list((root / "left").iterdir()):
        p.unlink()
    with pytest.raises(SequenceError, match="no stereo pairs"):
        open_sequence(root)


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    rig = StereoRig.rectified(160, 120, 100.0, 0.1)
    with pytest.raises(RuntimeError, match="stop"), SequenceWriter(tmp_path / "seq", rig) as w:
        w.add(0.0, textured(0), textured(1))
        raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []  # neither the folder nor its hidden partial sibling
    make_project_sequence(tmp_path / "seq", n=2)
    with (
        pytest.raises(RuntimeError, match="stop"),
        SequenceWriter(tmp_path / "seq", rig, overwrite=True) as w,
    ):
        raise RuntimeError("stop")
    assert [p.name for p in tmp_path.iterdir()] == ["seq"] and len(open_sequence(tmp_path / "seq")) == 2


def test_euroc_export_copies_the_area_annotation_only_when_frames_match(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from vision_submaps.datasets.euroc import write_euroc

    root = make_project_sequence(tmp_path / "seq")
    (root / "groundtruth" / "areas.csv").write_text("frame,area\n0,lab\n3,hall\n")
    out = write_euroc(open_sequence(root), tmp_path / "euroc")
    assert (out / "areas.csv").read_text() == "frame,area\n0,lab\n3,hall\n"
    assert (out / "mav0" / "cam0" / "data.csv").read_text().splitlines()[:2] == [
        "#timestamp [ns],filename",
        "0,0.png",
    ]
    gt_csv = out / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    assert gt_csv.read_text().splitlines()[0].split(",")[:2] == ["#timestamp", "p_RS_R_x [m]"]
    gt, src_gt = open_sequence(out).groundtruth, open_sequence(root).groundtruth
    assert gt is not None and src_gt is not None
    assert np.allclose(gt.T_world_cam, src_gt.T_world_cam, atol=1e-12)
    (root / "left" / "000001.png").unlink()  # frames 2.. now read as 1..: the annotation no longer fits
    out = write_euroc(open_sequence(root), tmp_path / "euroc", overwrite=True)
    assert len(open_sequence(out)) == 4 and not (out / "areas.csv").exists()
    assert "areas.csv not copied" in caplog.text


def test_size_mismatch_and_corrupt_image(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    root = make_project_sequence(tmp_path / "seq")
    cv2.imwrite(str(root / "right" / "000002.png"), textured(1, (80, 60)))
    seq = open_sequence(root)
    with pytest.raises(SequenceError, match=r"000002.png: size 80x60 differs from the left image's 160x120"):
        list(seq)
    (root / "left" / "000004.png").write_bytes(b"not a png")
    cv2.imwrite(str(root / "right" / "000002.png"), textured(102))
    with pytest.raises(InputError, match=r"000004.png: unreadable or corrupt image"):
        list(open_sequence(root))
    frames = list(open_sequence(root, skip_unreadable=True))
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert "000004.png" in caplog.text


def test_euroc_pairs_by_timestamp(tmp_path: Path, euroc_micro: Path) -> None:
    seq = open_sequence(euroc_micro)
    assert seq.layout == "euroc" and len(seq) == 95
    assert seq.image_size == (752, 480)
    assert seq.rate_hz == pytest.approx(20.0, rel=1e-3)
    assert seq.rig.baseline_m == pytest.approx(0.110, abs=1e-3)
    assert seq.groundtruth is not None
    assert any("without a left partner" in n for n in seq.skipped)  # cam1 lists 4 stamps with no cam0 image
    # A right image removed from a copy is reported and its left partner skipped, never mis-paired.
    copy = tmp_path / "euroc"
    shutil.copytree(euroc_micro / "mav0" / "cam0", copy / "mav0" / "cam0")
    shutil.copytree(euroc_micro / "mav0" / "cam1", copy / "mav0" / "cam1")
    lines = (copy / "mav0" / "cam1" / "data.csv").read_text().splitlines()
    del lines[5]
    (copy / "mav0" / "cam1" / "data.csv").write_text("\n".join(lines) + "\n")
    seq2 = open_sequence(copy)
    assert len(seq2) == 94
    assert all(f.left_path.name == f.right_path.name for f in seq2.frames)
    assert seq2.groundtruth is None


def _shift_right_stamps(mav0: Path, shift_ns: dict[int, int]) -> None:
    """Give cam1's images of an EuRoC folder other timestamps (line index in data.csv -> shift, ns)."""
    csv = mav0 / "cam1" / "data.csv"
    lines = csv.read_text().splitlines()
    for k, shift in shift_ns.items():
        stamp, name = lines[k + 1].split(",")
        new = f"{int(stamp) + shift}.png"
        (mav0 / "cam1" / "data" / name).rename(mav0 / "cam1" / "data" / new)
        lines[k + 1] = f"{int(stamp) + shift},{new}"
    csv.write_text("\n".join(lines) + "\n")


def test_euroc_pairs_cameras_stamped_apart_and_never_mis_pairs(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Right stamps a little off the left ones (cameras stamped separately) pair with their nearest left image;
    one off by 40 % of the frame period is left out, and neither neighbour takes it."""
    from vision_submaps.datasets.euroc import write_euroc

    src = open_sequence(make_project_sequence(tmp_path / "seq", n=6))  # 10 Hz: 100 ms apart
    euroc = write_euroc(src, tmp_path / "euroc")
    _shift_right_stamps(euroc / "mav0", {0: 1_500_000, 1: -3_000_000, 2: 40_000_000, 4: 9_000_000})
    with caplog.at_level("INFO", logger="vision_submaps.datasets.pairing"):
        seq = open_sequence(euroc)
    assert len(seq) == 5
    by_time = {round(f.timestamp_s, 6): f for f in seq.frames}
    assert sorted(by_time) == pytest.approx([0.0, 0.1, 0.3, 0.4, 0.5])  # the left stamps
    for f, k in zip(seq.frames, (0, 1, 3, 4, 5), strict=True):
        assert np.array_equal(seq.load(f).right, src.load(src.frames[k]).right)
    assert "3 pair(s) matched by nearest timestamp" in caplog.text and "up to 9 ms" in caplog.text
    assert any("1 left image(s) without a right partner" in n for n in seq.skipped)
    assert any("1 right image(s) without a left partner" in n for n in seq.skipped)
    # A timestamp listed twice is a broken list.
    csv = euroc / "mav0" / "cam0" / "data.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([*lines, lines[-1]]) + "\n")
    with pytest.raises(SequenceError, match=r"cam0/data.csv.*line 8: timestamp \d+ is listed twice"):
        open_sequence(euroc)


def test_rectified_copy_of_euroc(tmp_path: Path) -> None:
    """`rectify` of the real EuRoC frames: row misalignment well below 0.5 px (several px before)."""
    from vision_submaps.cli.sequences import rectify

    src = shared_data("sequences", "euroc_v101_micro")
    out = tmp_path / "rect"
    rectify(src, out, overwrite=False, skip_unreadable=False)
    seq = open_sequence(out)
    assert seq.layout == "vision_submaps" and len(seq) == 95 and seq.rig.is_rectified
    assert seq.rig.baseline_m == pytest.approx(0.110, abs=1e-3)
    frame = next(iter(seq))
    raw = open_sequence(src)
    raw_left = cv2.imread(str(raw.frames[0].left_path), cv2.IMREAD_GRAYSCALE)
    raw_right = cv2.imread(str(raw.frames[0].right_path), cv2.IMREAD_GRAYSCALE)
    assert row_misalignment_px(raw_left, raw_right)[0] > 2.0
    assert row_misalignment_px(frame.left, frame.right)[0] < 0.5
    # Ground truth is re-expressed for the rectified camera: the same centres, rotated axes.
    assert raw.groundtruth is not None and seq.groundtruth is not None
    t_raw, T_raw = raw.groundtruth.timestamps_s, raw.groundtruth.T_world_cam
    assert np.allclose(seq.groundtruth.T_world_cam[:, :3, 3], T_raw[:, :3, 3], atol=1e-6)
    R_rect_cam = seq.groundtruth.T_world_cam[0, :3, :3].T @ T_raw[0, :3, :3]
    assert np.allclose(R_rect_cam, raw.rig.R1, atol=1e-6)
    assert len(t_raw) == len(seq.groundtruth.timestamps_s)


def test_kitti_layout(tmp_path: Path) -> None:
    root = tmp_path / "00"
    (root / "image_0").mkdir(parents=True)
    (root / "image_1").mkdir()
    for k in range(3):
        cv2.imwrite(str(root / "image_0" / f"{k:06d}.png"), textured(k))
        cv2.imwrite(str(root / "image_1" / f"{k:06d}.png"), textured(k + 5))
    (root / "times.txt").write_text("0.0\n0.1\n0.2\n")
    P = "100 0 80 {} 0 100 60 0 0 0 1 0"
    (root / "calib.txt").write_text(f"P0: {P.format(0)}\nP1: {P.format(-54)}\n")
    rows = np.tile(np.eye(4)[:3].reshape(1, 12), (3, 1))
    rows[:, 11] = [0, 1, 2]
    np.savetxt(root / "poses.txt", rows)
    seq = open_sequence(root)
    assert seq.layout == "kitti" and len(seq) == 3 and seq.rig.baseline_m == pytest.approx(0.54)
    assert seq.groundtruth is not None and seq.groundtruth.T_world_cam[2, 2, 3] == 2.0


def test_prefetching_iteration_yields_the_same_frames(tmp_path: Path) -> None:
    root = make_project_sequence(tmp_path / "seq", n=6)
    (root / "left" / "000002.png").write_bytes(b"broken")
    seq = open_sequence(root, skip_unreadable=True)
    plain = list(seq.iter_from(1))
    ahead = list(seq.iter_from(1, prefetch=True))
    assert [f.index for f in ahead] == [f.index for f in plain] == [1, 3, 4, 5]
    assert all(
        np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
        for a, b in zip(ahead, plain, strict=True)
    )
    strict = open_sequence(root)
    with pytest.raises(InputError, match="000002.png"):
        list(strict.iter_from(0, prefetch=True))


def test_frame_reader_reads_ahead_only_when_asked(tmp_path: Path) -> None:
    """Reading ahead on every second frame yields the same frames; a pending read of a broken pair raises at the
    next step, naming the file."""
    root = make_project_sequence(tmp_path / "seq", n=6)
    seq = open_sequence(root)
    plain = list(seq.iter_from(0))
    got = []
    with seq.reader(0) as reader:
        for frame in reader:
            got.append(frame)
            if frame.index % 2 == 0:
                reader.read_ahead()
                reader.read_ahead()  # a second call while one read is pending does nothing
    assert [f.index for f in got] == list(range(6))
    assert all(np.array_equal(a.left, b.left) for a, b in zip(got, plain, strict=True))
    (root / "left" / "000003.png").write_bytes(b"broken")
    with seq.reader(2) as reader, pytest.raises(InputError, match="000003.png"):
        for _ in reader:
            reader.read_ahead()


def test_rendered_world_round_trips_through_the_euroc_layout(tmp_path: Path, small_ring_loop: Path) -> None:
    """A rendered world written as EuRoC reads back with the same frames, rig, poses and area truth."""
    from vision_submaps.core.geometry import so3_log
    from vision_submaps.datasets.euroc import write_euroc
    from vision_submaps.evaluation.truth import read_truth

    # Every 40th frame of ring/loop: the camera leaves the lab for the north corridor at kept frame 4.
    src_dir = small_ring_loop
    src = open_sequence(src_dir)
    out = write_euroc(src, tmp_path / "euroc")
    seq = open_sequence(out)

    # (a) layout, pairs, timestamps, pixels.
    assert seq.layout == "euroc" and not seq.skipped
    assert len(seq) == len(src) == 6
    assert np.allclose(
        [f.timestamp_s for f in seq.frames], [f.timestamp_s for f in src.frames], rtol=0, atol=1e-12
    )
    a, b = next(iter(seq)), next(iter(src))
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    # (b) the imported rig is the source's ideal pinhole pair (still a pass-through, not re-rectified).
    assert seq.rig.is_rectified and seq.rig.allclose(src.rig, atol=1e-12)
    assert seq.rectified_rig.focal_px == pytest.approx(200.0, rel=1e-6)
    assert seq.rectified_rig.baseline_m == pytest.approx(0.12, rel=1e-6)
    assert seq.rectified_rig.focal_px == pytest.approx(src.rectified_rig.focal_px, rel=1e-6)
    assert seq.rectified_rig.baseline_m == pytest.approx(src.rectified_rig.baseline_m, rel=1e-6)
    # (c) left-camera ground truth through T_BS(cam0) = I.
    assert seq.groundtruth is not None and src.groundtruth is not None
    assert np.allclose(seq.groundtruth.timestamps_s, src.groundtruth.timestamps_s, rtol=0, atol=1e-12)
    T_a, T_b = seq.groundtruth.T_world_cam, src.groundtruth.T_world_cam
    assert np.max(np.linalg.norm(T_a[:, :3, 3] - T_b[:, :3, 3], axis=1)) < 1e-9
    assert (
        max(np.linalg.norm(so3_log(Ra.T @ Rb)) for Ra, Rb in zip(T_a[:, :3, :3], T_b[:, :3, :3], strict=True))
        < 1e-9
    )
    # (d) the area annotation gives the source's transitions.
    assert (
        read_truth(out / "areas.csv").transitions
        == read_truth(src_dir).transitions
        == [(4, "lab", "north_corridor")]
    )
    with pytest.raises(OutputError, match="exists"):
        write_euroc(src, out)


def test_raw_rig_round_trips_through_the_euroc_layout(tmp_path: Path) -> None:
    """A distorted, rotated rig survives sensor.yaml (T_BS of cam1 = T_left_right) and is rectified alike."""
    from vision_submaps.datasets.euroc import write_euroc

    K = np.array([[110.0, 0.0, 81.0], [0.0, 108.0, 58.5], [0.0, 0.0, 1.0]])
    K2 = np.array([[112.0, 0.0, 79.0], [0.0, 111.0, 61.0], [0.0, 0.0, 1.0]])
    R = so3_exp([0.01, -0.02, 0.005])
    rig = StereoRig(
        K,
        np.array([-0.2, 0.05, 1e-3, -2e-4]),
        K2,
        np.array([-0.18, 0.04, 0.0, 1e-4, 0.01]),
        R,
        np.array([-0.11, 0.002, 0.001]),
        (160, 120),
    )
    with SequenceWriter(tmp_path / "raw", rig) as w:
        for k in range(3):
            w.add(0.05 * k, textured(k), textured(k + 7))
    src = open_sequence(tmp_path / "raw")
    seq = open_sequence(write_euroc(src, tmp_path / "euroc"))
    assert not seq.rig.is_rectified and seq.rig.allclose(rig, atol=1e-12)
    assert seq.groundtruth is None and not (tmp_path / "euroc" / "areas.csv").exists()
    for a, b in zip(seq, src, strict=True):
        assert a.timestamp_s == pytest.approx(b.timestamp_s, abs=1e-12)
        assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)


def test_generate_cli_writes_the_euroc_layout(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from vision_submaps.cli import app

    out = tmp_path / "studio"
    args = ["generate", "studio", "-t", "tour", "--frames", "2", "--workers", "1", "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--layout", "euroc"])
    assert result.exit_code == 0, result.output
    seq = open_sequence(out)
    assert seq.layout == "euroc" and len(seq) == 2 and seq.rig.is_rectified
    assert seq.groundtruth is not None and len(seq.groundtruth.timestamps_s) == 2
    assert (out / "areas.csv").read_text().splitlines() == ["frame,area", "0,studio", "1,studio"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["studio"]  # the intermediate render is gone
    assert CliRunner().invoke(app, [*args, "--layout", "euroc"]).exit_code == 1  # exists, no --overwrite
    assert CliRunner().invoke(app, [*args, "--layout", "kitti", "--overwrite"]).exit_code == 1
