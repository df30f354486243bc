"""The EuRoC/ASL layout: reading a recording (``mav0/cam0``, ``mav0/cam1``) and writing any sequence in it.

Each camera lists its images in ``data.csv`` by timestamp in nanoseconds, so left and right are paired by
timestamp (:mod:`vision_submaps.datasets.pairing`); the rig comes from the two ``sensor.yaml`` files and the
ground truth (body poses turned into left-camera poses) from ``state_groundtruth_estimate0``.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from vision_submaps.camera.dataset_rigs import read_euroc_rig, write_euroc_rig
from vision_submaps.core.errors import OutputError, SequenceError
from vision_submaps.core.formats import StagedFolder, read_image, write_csv, write_image
from vision_submaps.core.geometry import matrix_to_quat_xyzw, quat_xyzw_to_matrix, se3
from vision_submaps.datasets.base import GroundTruth, Sequence
from vision_submaps.datasets.pairing import pair_by_timestamp

log = logging.getLogger(__name__)

# ---------------------------------------------------------------------- reading


def _read_euroc_list(csv_path: Path) -> dict[int, Path]:
    if not csv_path.is_file():
        raise SequenceError(csv_path, "camera list data.csv not found")
    out: dict[int, Path] = {}
    for k, line in enumerate(csv_path.read_text(errors="replace").splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = [p.strip() for p in line.split(",")]
        if len(parts) < 2:
            raise SequenceError(csv_path, f"line {k}: expected 'timestamp [ns],filename'")
        try:
            stamp = int(parts[0])
        except ValueError:
            raise SequenceError(
                csv_path, f"line {k}: timestamp '{parts[0]}' is not an integer (ns)"
            ) from None
        if stamp in out:
            raise SequenceError(
                csv_path, f"line {k}: timestamp {stamp} is listed twice (also for {out[stamp].name})"
            )
        out[stamp] = csv_path.parent / "data" / parts[1]
    return out


def _read_euroc_groundtruth(mav0: Path, root: Path, T_body_cam0: NDArray[np.float64]) -> GroundTruth | None:
    """Body poses of ``state_groundtruth_estimate0`` turned into left-camera poses, or a left-camera file.

    Besides the standard EuRoC ground truth, a ``groundtruth*/*.txt|csv`` file in the sequence root with rows
    ``timestamp_ns, px, py, pz, qw, qx, qy, qz`` of the left camera is accepted (ORB-SLAM3's EuRoC files).
    """
    body_csv = mav0 / "state_groundtruth_estimate0" / "data.csv"
    files: list[tuple[Path, bool]] = []
    if body_csv.is_file():
        files.append((body_csv, True))
    files += [
        (p, False)
        for d in sorted(root.glob("groundtruth*"))
        if d.is_dir()
        for p in sorted(d.iterdir())
        if p.suffix in (".txt", ".csv")
    ]
    for p, is_body in files:
        try:
            data = np.loadtxt(p, delimiter=",", comments="#", ndmin=2, usecols=range(8))
        except ValueError as exc:
            raise SequenceError(
                p, f"ground truth is not 'timestamp_ns, p xyz, q wxyz' rows ({exc})"
            ) from None
        if data.size == 0:
            continue
        poses = np.stack([se3(quat_xyzw_to_matrix([r[5], r[6], r[7], r[4]]), r[1:4]) for r in data])
        if is_body:
            poses = poses @ T_body_cam0
        return GroundTruth(data[:, 0] * 1e-9, poses, p)
    return None


def open_euroc(path: Path) -> Sequence:
    mav0 = path / "mav0" if (path / "mav0").is_dir() else path
    cams = [mav0 / "cam0", mav0 / "cam1"]
    for cam in cams:
        if not (cam / "sensor.yaml").is_file():
            raise SequenceError(cam, "sensor.yaml not found (needed for the calibration)")
    rig = read_euroc_rig(cams[0] / "sensor.yaml", cams[1] / "sensor.yaml")
    frames, notes = pair_by_timestamp(
        path, _read_euroc_list(cams[0] / "data.csv"), _read_euroc_list(cams[1] / "data.csv"), 1e-9
    )
    data = yaml.safe_load(
        "\n".join(l for l in (cams[0] / "sensor.yaml").read_text().splitlines() if not l.startswith("%"))
    )
    T_BS = np.asarray(data["T_BS"]["data"], dtype=np.float64).reshape(4, 4)
    gt = _read_euroc_groundtruth(mav0, path if mav0 != path else path.parent, T_BS)
    return Sequence(path, "euroc", rig, frames, gt, notes, name=path.name)


# ---------------------------------------------------------------------- writing

#: Header of ``mav0/state_groundtruth_estimate0/data.csv`` (EuRoC's column names and order).
EUROC_GROUNDTRUTH_COLUMNS = (
    "#timestamp",
    "p_RS_R_x [m]",
    "p_RS_R_y [m]",
    "p_RS_R_z [m]",
    "q_RS_w []",
    "q_RS_x []",
    "q_RS_y []",
    "q_RS_z []",
    "v_RS_R_x [m s^-1]",
    "v_RS_R_y [m s^-1]",
    "v_RS_R_z [m s^-1]",
    "b_w_RS_S_x [rad s^-1]",
    "b_w_RS_S_y [rad s^-1]",
    "b_w_RS_S_z [rad s^-1]",
    "b_a_RS_S_x [m s^-2]",
    "b_a_RS_S_y [m s^-2]",
    "b_a_RS_S_z [m s^-2]",
)


def write_euroc(
    seq: Sequence,
    out_dir: str | Path,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write a sequence in the EuRoC/ASL layout, with its ground truth; readable again by ``open_sequence``.

    The rig goes to the two ``sensor.yaml`` files (:func:`~vision_submaps.camera.dataset_rigs.write_euroc_rig`:
    the body frame is the left camera, cam0's ``T_BS`` is the identity and cam1's is ``T_left_right``;
    ``rate_hz`` is the median rate of the timestamps). The raw images are written as stored (PNG files are
    copied byte for byte, other formats re-encoded as PNG), and ``sensor.yaml`` holds the raw rig, so the EuRoC
    reader rectifies exactly as the source's reader does (an ideal rectified rig stays a pass-through). Output::

        OUT/mav0/cam0/data.csv                         #timestamp [ns],filename
        OUT/mav0/cam0/data/<timestamp_ns>.png
        OUT/mav0/cam0/sensor.yaml                      T_BS = I, intrinsics [fu, fv, cu, cv], radial-tangential
        OUT/mav0/cam1/...                              the same for the right camera, T_BS = T_left_right
        OUT/mav0/state_groundtruth_estimate0/data.csv  T_world_leftcam per pose: ns, p xyz, q wxyz, then
                                                       velocity and IMU biases (zeros; not known)
        OUT/areas.csv                                  frame,area (a copy of the source's groundtruth/areas.csv)

    Timestamps are rounded to integer nanoseconds. Every frame of the source is written, in order, so the
    frame indices of ``OUT/areas.csv`` are those of the source; a source that dropped frames while being read
    (``seq.skipped``) would shift them, and its annotation is then not copied (with a warning). Score a run
    with ``vision-submaps evaluate RESULTS --truth OUT``: the poses come from the ground truth, the areas from
    ``OUT/areas.csv``. The folder is written as a hidden ``.partial`` sibling and renamed at the end
    (:class:`~vision_submaps.core.formats.StagedFolder`), so an interrupted write never looks complete.

    Args:
        seq: the source sequence (any layout :func:`~vision_submaps.datasets.sequence.open_sequence` reads).
        out_dir: the output folder.
        overwrite: replace ``out_dir`` if it exists.
        progress: called as ``progress(frames_done, frames_total)`` while images are written.

    Returns:
        ``out_dir``.

    Raises:
        OutputError: ``out_dir`` exists and ``overwrite`` is False, or cannot be written.
        SequenceError: two frames share a timestamp after rounding to nanoseconds.
        CalibrationError: the rig cannot be expressed as EuRoC pinhole/radial-tangential cameras.
    """
    out = Path(out_dir)
    stamps_ns = [round(f.timestamp_s * 1e9) for f in seq.frames]
    if len(set(stamps_ns)) != len(stamps_ns):
        raise SequenceError(seq.path, "two frames share a timestamp after rounding to nanoseconds")
    areas = seq.path / "groundtruth" / "areas.csv"
    if areas.is_file() and seq.skipped:
        log.warning(
            "%s not copied: frames were dropped while reading %s, so its frame indices do not match",
            areas,
            seq.path,
        )
    try:
        with StagedFolder(out, overwrite) as stage:
            mav0 = stage.path / "mav0"
            cams = [mav0 / "cam0", mav0 / "cam1"]
            write_euroc_rig(cams[0] / "sensor.yaml", cams[1] / "sensor.yaml", seq.rig, seq.rate_hz)
            _write_euroc_images(seq, cams, stamps_ns, progress)
            gt = seq.groundtruth
            if gt is not None:
                _write_euroc_groundtruth(mav0 / "state_groundtruth_estimate0" / "data.csv", gt)
            if areas.is_file() and not seq.skipped:
                shutil.copyfile(areas, stage.path / "areas.csv")
    except OSError as exc:
        raise OutputError(out, f"cannot write the EuRoC sequence ({exc})") from exc
    log.info("wrote %d stereo pairs in the EuRoC layout to %s", len(seq), out)
    return out


def _write_euroc_images(
    seq: Sequence, cams: list[Path], stamps_ns: list[int], progress: Callable[[int, int], None] | None
) -> None:
    """The raw images of every frame into ``cam0/data`` and ``cam1/data`` (PNG copied byte for byte), then the
    two ``data.csv`` lists."""
    for cam in cams:
        (cam / "data").mkdir()
    for k, (ref, ns) in enumerate(zip(seq.frames, stamps_ns, strict=True)):
        for src, cam in ((ref.left_path, cams[0]), (ref.right_path, cams[1])):
            dst = cam / "data" / f"{ns}.png"
            if src.suffix.lower() == ".png":
                shutil.copyfile(src, dst)
            else:
                write_image(dst, read_image(src, grey=False))
        if progress:
            progress(k + 1, len(seq))
    for cam in cams:
        write_csv(cam / "data.csv", ("#timestamp [ns]", "filename"), [(ns, f"{ns}.png") for ns in stamps_ns])


def _write_euroc_groundtruth(csv_path: Path, gt: GroundTruth) -> None:
    """Left-camera poses as EuRoC ground-truth rows: ns, p xyz, q wxyz, then velocity and IMU biases (zero)."""
    rows = []
    for t, T in zip(gt.timestamps_s, gt.T_world_cam, strict=True):
        qx, qy, qz, qw = matrix_to_quat_xyzw(T[:3, :3])
        rows.append([round(float(t) * 1e9), *(float(v) for v in (*T[:3, 3], qw, qx, qy, qz))] + [0.0] * 9)
    write_csv(csv_path, EUROC_GROUNDTRUTH_COLUMNS, rows)
