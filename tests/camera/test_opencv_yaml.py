"""The project's rig file (OpenCV FileStorage YAML): round trip, and one-line errors naming file and field."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.camera.rigs import edited_rig_file, raw_rig
from vision_submaps.camera.opencv_yaml import read_rig, write_rig
from vision_submaps.camera.rig import StereoRig
from vision_submaps.core.errors import CalibrationError


def test_rig_yaml_round_trip(tmp_path: Path) -> None:
    rig = raw_rig()
    path = write_rig(tmp_path / "rig.yaml", rig)
    again = read_rig(path)
    assert again.allclose(rig, atol=1e-12)
    assert np.allclose(again.P2, rig.P2) and np.allclose(again.Q, rig.Q)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)  # readable by OpenCV itself
    assert np.allclose(fs.getNode("M1").mat(), rig.K_left)
    assert int(fs.getNode("image_width").real()) == 640
    fs.release()


def test_broken_rig_files(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="not found"):
        read_rig(tmp_path / "missing.yaml")
    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("this: [is, not, a rig\n")
    with pytest.raises(CalibrationError, match="garbage.yaml"):
        read_rig(garbage)
    rig_path = write_rig(tmp_path / "rig.yaml", raw_rig())
    text = rig_path.read_text()
    no_t = tmp_path / "no_t.yaml"
    no_t.write_text(text.replace("T: !!opencv-matrix", "T_unused: !!opencv-matrix"))
    with pytest.raises(CalibrationError, match="missing matrix 'T'"):
        read_rig(no_t)
    zero = StereoRig.rectified(640, 480, 400, 0.1)
    path = write_rig(tmp_path / "zero.yaml", zero)
    path.write_text(
        path.read_text().replace("-1.0000000000000001e-01", "0.").replace("-0.10000000000000001", "0.")
    )
    with pytest.raises(CalibrationError, match="baseline"):
        read_rig(path)


_M1_HEAD = "M1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("image_width: 640", "image_width: 64O", r"'image_width' is '64O', not a whole number of pixels \(line 3\)"),
        ("image_width: 640", "image_width: abc", r"'image_width' is 'abc', not a whole number"),
        ("image_height: 480", "image_height: 0", r"'image_height' is 0, not a positive whole number"),
        ("image_height: 480", "image_height: 480.5", r"'image_height' is 480.5, not a positive whole number"),
        ("image_height: 480", "image_hieght: 480", r"missing number 'image_height'"),
        ("D1: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d", "D1: !!opencv-matrix\n   rows: 1\n   cols: 5",
         r"'D1' has no 'dt' entry \(is the file truncated\?\)"),
        (_M1_HEAD, "M1: !!opencv-matrix\n   rows: 2\n   cols: 3\n   dt: d\n", r"'M1' has a different number of 'data' values"),
        (_M1_HEAD + "   data: [ 450.,", _M1_HEAD + "   data: [ abc,", r"'M1' has non-numeric 'data' values"),
        (_M1_HEAD + "   data: [", "M1: [", r"'M1' is not an OpenCV matrix"),
        ("R: !!opencv-matrix\n   rows: 3\n   cols: 3", "R: !!opencv-matrix\n   rows: 1\n   cols: 9", r"'R' is 1x9, expected 3x3"),
        ("T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [",
         "T: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n   data: [ 0.,", r"'T' is 4x1, expected 3x1"),
        ("D2: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [",
         "D2: !!opencv-matrix\n   rows: 1\n   cols: 6\n   dt: d\n   data: [ 0.,", r"'D2' is 1x6; distortion is a 1xk vector"),
        ("   data: [ 455.,", "   data: [ .nan,", r"'M2' has non-finite values"),
        (_M1_HEAD + "   data: [ 450.,", _M1_HEAD + "   data: [ -450.,", r"'M1' is not a camera matrix"),
        ("image_width: 640", "image_width: [", r"not valid OpenCV FileStorage YAML: the parser stopped at line 4 \('image_height: 480'\)"),
    ],
)  # fmt: skip
def test_rig_file_errors_name_the_file_and_the_field(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    """Each broken rig file gives one line naming the file and the field, never OpenCV's own error text."""
    path = edited_rig_file(tmp_path, old, new)
    with pytest.raises(CalibrationError, match=message) as info:
        read_rig(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and "\n" not in text and "OpenCV(" not in text
    assert info.value.path == path


def test_truncated_and_empty_rig_files(tmp_path: Path) -> None:
    text = write_rig(tmp_path / "good.yaml", raw_rig()).read_text()
    cut = tmp_path / "cut.yaml"
    cut.write_text(text[: text.index("   dt: d", text.index("D1:"))])  # the file stops inside D1
    with pytest.raises(CalibrationError, match=r"cut.yaml: 'D1' has no 'dt' entry"):
        read_rig(cut)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(CalibrationError, match=r"empty.yaml: empty or not a text file"):
        read_rig(empty)
    with pytest.raises(CalibrationError, match=r"is a folder, not a rig file"):
        read_rig(tmp_path)
