"""`vision-submaps info` and `rectify` from the command line: output, help, one-line errors and exit codes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import typer
from typer.testing import CliRunner

from tests.conftest import shared_data
from tests.datasets.test_sequence import make_project_sequence
from vision_submaps.cli import app

runner = CliRunner()


def test_help_on_every_command() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    commands = sorted(typer.main.get_command(app).commands)  # type: ignore[attr-defined]
    assert "info" in commands and "rectify" in commands
    for name in commands:
        sub = runner.invoke(app, [name, "--help"])
        assert sub.exit_code == 0, name
        assert "Usage" in sub.output


def test_info_and_rectify(tmp_path: Path) -> None:
    seq = make_project_sequence(tmp_path / "seq")
    result = runner.invoke(app, ["info", str(seq)])
    assert result.exit_code == 0, result.output
    assert "vision_submaps" in result.output and "160x120" in result.output and "0.1000 m" in result.output
    result = runner.invoke(app, ["rectify", str(seq), "--out", str(tmp_path / "copy")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "copy" / "frames.csv").is_file() and (tmp_path / "copy" / "rig.yaml").is_file()
    again = runner.invoke(app, ["rectify", str(seq), "--out", str(tmp_path / "copy")])
    assert again.exit_code == 1 and "exists" in again.output


def test_errors_are_one_line_with_exit_code_1(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "vision_submaps", "info", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 1
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "missing" in lines[0] and "not found" in lines[0]
    assert "Traceback" not in proc.stderr
    debug = subprocess.run(
        [sys.executable, "-m", "vision_submaps", "--debug", "info", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
    )
    assert debug.returncode != 0 and "Traceback" in debug.stderr


def test_info_warns_when_the_images_do_not_match_the_rig(tmp_path: Path) -> None:
    """`info` shows the size of the images on disk and warns when the rig is calibrated for another size."""
    from vision_submaps.camera.opencv_yaml import write_rig
    from vision_submaps.camera.rig import StereoRig

    seq = make_project_sequence(tmp_path / "seq")  # 160x120 images
    result = runner.invoke(app, ["info", str(seq)])
    assert result.exit_code == 0, result.output
    assert "warning" not in result.output and "calibrated for" not in result.output
    write_rig(seq / "rig.yaml", StereoRig.rectified(200, 150, 100.0, 0.1))
    result = runner.invoke(app, ["info", str(seq)])
    assert result.exit_code == 0, result.output
    resolution = [line for line in result.output.splitlines() if "resolution" in line]
    assert len(resolution) == 1 and "160x120" in resolution[0]
    calibrated = [line for line in result.output.splitlines() if "rig calibrated for" in line]
    assert len(calibrated) == 1 and "200x150" in calibrated[0]
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert warnings == [
        f"warning: the images are 160x120 but the rig ({seq / 'rig.yaml'}) is calibrated for 200x150: "
        "run and rectify will fail on this sequence"
    ]
    first_left = sorted((seq / "left").iterdir())[0]
    first_left.write_bytes(b"not an image")
    result = runner.invoke(app, ["info", str(seq)])
    assert result.exit_code == 0, result.output
    assert (
        f"warning: the first pair cannot be read: {first_left}: unreadable or corrupt image" in result.stderr
    )


def test_broken_rig_file_is_one_line_naming_the_file_and_the_field(tmp_path: Path) -> None:
    """A truncated or mistyped rig.yaml: `info` and `landmarks --rig` give one line with the file and field."""
    seq = make_project_sequence(tmp_path / "seq")
    rig_file = seq / "rig.yaml"
    good = rig_file.read_text()
    left, right = sorted((seq / "left").iterdir())[0], sorted((seq / "right").iterdir())[0]
    for text, field in (
        (
            good[: good.index("   dt: d", good.index("D1:"))],
            "'D1' has no 'dt' entry (is the file truncated?)",
        ),
        (good.replace("image_width: 160", "image_width: 16O"), "'image_width' is '16O', not a whole number"),
    ):
        rig_file.write_text(text)
        for args in (
            ["info", str(seq)],
            ["landmarks", str(left), str(right), "--out", str(tmp_path / "out"), "--rig", str(rig_file)],
        ):
            result = runner.invoke(app, args)
            assert result.exit_code == 1, result.output
            lines = [line for line in result.stderr.splitlines() if line.strip()]
            assert len(lines) == 1, result.stderr
            assert lines[0].startswith(f"error: {rig_file}: {field}"), lines[0]
            assert "OpenCV(" not in result.output


def test_landmarks_rig_takes_the_euroc_folders(tmp_path: Path) -> None:
    """On a raw EuRoC pair `landmarks` needs the rig; --rig takes the sequence folder, mav0 or cam0/sensor.yaml,
    and the 3-D points follow Z = f b / d with EuRoC's rectified focal length and 0.110 m baseline."""
    import numpy as np

    seq = shared_data("sequences", "euroc_v101_micro")
    mav0 = seq / "mav0"
    name = sorted((mav0 / "cam0" / "data").iterdir())[10].name
    pair = [str(mav0 / "cam0" / "data" / name), str(mav0 / "cam1" / "data" / name)]
    result = runner.invoke(app, ["landmarks", *pair, "--out", str(tmp_path / "raw")])
    assert result.exit_code == 1 and "NOT rectified" in result.output
    assert "EuRoC mav0 folder" in result.output and "KITTI" in result.output
    assert len([line for line in result.output.splitlines() if "NOT rectified" in line]) == 1  # said once
    csv_texts = []
    for k, rig in enumerate((seq, mav0, mav0 / "cam0" / "sensor.yaml")):
        out = tmp_path / f"out{k}"
        result = runner.invoke(app, ["landmarks", *pair, "--out", str(out), "--rig", str(rig)])
        assert result.exit_code == 0, result.output
        csv_texts.append((out / "landmarks.csv").read_text())
    assert csv_texts[0] == csv_texts[1] == csv_texts[2]
    rows = np.genfromtxt(tmp_path / "out0" / "landmarks.csv", delimiter=",", names=True)
    assert rows.size > 100
    f_times_b = rows["Z_m"] * rows["disparity_px"]
    assert np.allclose(f_times_b, 436.24 * 0.1101, rtol=2e-3)  # rectified f ≈ 436.24 px, baseline 0.1101 m
    assert 1.0 < float(np.median(rows["Z_m"])) < 6.0  # V1_01 is a 4 m x 5 m room
    result = runner.invoke(
        app, ["landmarks", *pair, "--out", str(tmp_path / "x"), "--rig", str(seq / "README.txt")]
    )
    assert result.exit_code == 1 and "not a rig file of a known format" in result.output
    assert "Kalibr camchain.yaml" in result.output


def test_import_pairs_makes_a_sequence_from_two_folders(tmp_path: Path) -> None:
    """Two image folders and a rig file become a project sequence: pairs in name order, k / rate timestamps,
    the rig copied; unequal folders and images of the wrong size are one error each, and nothing is written."""
    import numpy as np

    from vision_submaps.camera.opencv_yaml import write_rig
    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.core.formats import write_image
    from vision_submaps.datasets.sequence import open_sequence

    rng = np.random.default_rng(0)
    left, right = tmp_path / "L", tmp_path / "R"
    left.mkdir()
    right.mkdir()
    imgs = [rng.integers(0, 255, (48, 64), dtype=np.uint8) for _ in range(6)]
    for k in range(3):
        write_image(left / f"left_{k:02d}.png", imgs[2 * k])
        write_image(right / f"right_{k:02d}.png", imgs[2 * k + 1])
    rig_file = tmp_path / "rig.yaml"
    write_rig(rig_file, StereoRig.rectified(64, 48, focal_px=50.0, baseline_m=0.1))
    out = tmp_path / "seq"
    res = runner.invoke(
        app, ["import-pairs", str(left), str(right), "--rig", str(rig_file), "--out", str(out), "--rate", "4"]
    )
    assert res.exit_code == 0, res.output
    seq = open_sequence(out)
    assert len(seq) == 3 and [f.timestamp_s for f in seq.frames] == [0.0, 0.25, 0.5]
    assert seq.rig.is_rectified and abs(seq.rig.baseline_m - 0.1) < 1e-12
    for k, frame in enumerate(seq):
        np.testing.assert_array_equal(frame.left, imgs[2 * k])
        np.testing.assert_array_equal(frame.right, imgs[2 * k + 1])
    write_image(right / "right_03.png", imgs[0])
    res = runner.invoke(
        app, ["import-pairs", str(left), str(right), "--rig", str(rig_file), "--out", str(tmp_path / "a")]
    )
    assert res.exit_code == 1 and "4 images but 3" in res.output and "right_03.png" in res.output
    write_image(left / "left_03.png", np.zeros((40, 64), np.uint8))
    res = runner.invoke(
        app, ["import-pairs", str(left), str(right), "--rig", str(rig_file), "--out", str(tmp_path / "b")]
    )
    assert res.exit_code == 1 and "left_03.png" in res.output and "64x40" in res.output
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_info_and_rectify_a_fisheye_sequence(tmp_path: Path) -> None:
    import numpy as np

    from vision_submaps.camera.opencv_yaml import read_rig, write_rig
    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.core.geometry import so3_exp
    from vision_submaps.datasets.sequence import open_sequence

    seq = make_project_sequence(tmp_path / "seq")  # 160x120 images
    K = np.array([[80.0, 0.0, 80.0], [0.0, 80.0, 60.0], [0.0, 0.0, 1.0]])
    D = np.array([0.01, -0.005, 0.001, 0.0])
    write_rig(
        seq / "rig.yaml",
        StereoRig(
            K,
            D,
            K,
            D,
            so3_exp([0.0, 0.02, 0.0]),
            [-0.1, 0.0, 0.0],
            (160, 120),
            distortion_model="equidistant",
        ),
    )
    result = runner.invoke(app, ["info", str(seq)])
    assert result.exit_code == 0, result.output
    assert "equidistant (fisheye)" in result.output
    result = runner.invoke(app, ["rectify", str(seq), "--out", str(tmp_path / "copy")])
    assert result.exit_code == 0, result.output
    rectified = read_rig(tmp_path / "copy" / "rig.yaml")
    assert rectified.is_rectified and rectified.distortion_model == "radtan"
    assert rectified.focal_px == open_sequence(seq).rectified_rig.focal_px
