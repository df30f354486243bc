"""Stereo sequence readers behind one entry point, :func:`open_sequence`, which detects the layout.

Supported layouts (see ``sequences/README.md``): EuRoC/ASL, KITTI odometry, and the project's own layout.
Frames are streamed one pair at a time (memory does not grow with the sequence length); left and right images
are paired by timestamp, and a frame without its partner is reported once and skipped, never mis-paired. Raw
rigs are rectified on the fly, so every :class:`StereoFrame` holds a rectified pair described by
``Sequence.rectified_rig``.

Ground truth, when present, is exposed as :attr:`Sequence.groundtruth` for evaluation and tests. The pipeline
never reads it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from vision_submaps.camera.rig import (
    StereoRig,
    read_any_rig,
    read_euroc_rig,
    read_kitti_rig,
    read_rig,
    write_euroc_rig,
    write_rig,
)
from vision_submaps.core.errors import InputError, OutputError, SequenceError
from vision_submaps.core.formats import (
    StagedFolder,
    list_images,
    read_csv,
    read_image,
    read_tum,
    write_csv,
    write_image,
)
from vision_submaps.core.geometry import quat_xyzw_to_matrix, se3

log = logging.getLogger(__name__)

LAYOUTS = ("euroc", "kitti", "vision_submaps")
_LAYOUT_HELP = (
    "EuRoC/ASL (mav0/cam0/data.csv, mav0/cam1/data.csv), KITTI odometry (image_0/, image_1/, times.txt, calib.txt), "
    "vision_submaps (sequence.yaml, rig.yaml, frames.csv)"
)


@dataclass(frozen=True)
class GroundTruth:
    """Ground-truth poses of the left camera (for evaluation only).

    Attributes:
        timestamps_s: (M,) seconds, on the sequence's clock.
        T_world_cam: (M, 4, 4) left-camera poses (raw left camera frame) in the ground truth's world frame.
        source: the file they came from.
    """

    timestamps_s: NDArray[np.float64]
    T_world_cam: NDArray[np.float64]
    source: Path


@dataclass(frozen=True)
class FrameRef:
    """Where one stereo pair lives on disk (no pixels loaded)."""

    index: int  # position in the sequence after pairing, 0-based
    timestamp_s: float  # seconds
    left_path: Path
    right_path: Path


@dataclass(frozen=True)
class StereoFrame:
    """One rectified stereo pair.

    Attributes:
        index: 0-based frame index in the sequence.
        timestamp_s: seconds.
        left: (H, W) uint8 rectified left image.
        right: (H, W) uint8 rectified right image.
        left_path: source file of the left image.
        right_path: source file of the right image.
    """

    index: int
    timestamp_s: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    left_path: Path
    right_path: Path


@dataclass
class Sequence:
    """A stereo sequence on disk: its rig, its frame list and (optionally) ground truth.

    Iterating yields :class:`StereoFrame` objects with rectified grey images, loaded lazily.

    Attributes:
        path: the sequence folder.
        layout: one of :data:`LAYOUTS`.
        rig: the calibration of the raw images.
        frames: the paired frames, in time order.
        groundtruth: left-camera poses, or None.
        skipped: human-readable notes on frames dropped while pairing (missing partner or file).
        name: a short name for reports.
        skip_unreadable: when True an unreadable image is skipped with a warning instead of raising.
    """

    path: Path
    layout: str
    rig: StereoRig
    frames: list[FrameRef]
    groundtruth: GroundTruth | None = None
    skipped: list[str] = field(default_factory=list)
    name: str = ""
    skip_unreadable: bool = False

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def rectified_rig(self) -> StereoRig:
        """The rig of the rectified frames this sequence yields."""
        return self.rig.rectified_rig()

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.rig.image_size

    @property
    def rate_hz(self) -> float:
        """Median frame rate from the timestamps (nan with fewer than two frames)."""
        if len(self.frames) < 2:
            return math.nan
        dt = np.diff([f.timestamp_s for f in self.frames])
        return float(1.0 / np.median(dt))

    def load(self, ref: FrameRef) -> StereoFrame:
        """Read and rectify one pair.

        Raises:
            InputError: an image is missing or unreadable.
            SequenceError: the two images differ in size or do not match the rig.
        """
        left = read_image(ref.left_path)
        right = read_image(ref.right_path)
        if left.shape != right.shape:
            raise SequenceError(
                ref.right_path,
                f"size {right.shape[1]}x{right.shape[0]} differs from the left image's {left.shape[1]}x{left.shape[0]} "
                f"({ref.left_path.name})",
            )
        w, h = self.rig.image_size
        if left.shape[1] != w or left.shape[0] != h:
            raise SequenceError(
                ref.left_path,
                f"image is {left.shape[1]}x{left.shape[0]} but the rig ({self.rig.source}) is {w}x{h}",
            )
        left_r, right_r = self.rig.rectify_pair(left, right)
        return StereoFrame(ref.index, ref.timestamp_s, left_r, right_r, ref.left_path, ref.right_path)

    def __iter__(self) -> Iterator[StereoFrame]:
        return self.iter_from(0)

    def iter_from(self, start: int, prefetch: bool = False) -> Iterator[StereoFrame]:
        """Frames from index ``start`` on (used to resume an interrupted run).

        Args:
            start: first frame index.
            prefetch: read and rectify the next pair in a background thread while the caller works on the
                current one (OpenCV releases the GIL while decoding and remapping). At most one pair is held
                in advance, so memory stays bounded. A caller that wants to choose when the next read runs uses
                :meth:`reader` instead.
        """
        with self.reader(start, background=prefetch) as reader:
            for frame in reader:
                reader.read_ahead()
                yield frame

    def reader(self, start: int = 0, background: bool = True) -> FrameReader:
        """A :class:`FrameReader` over the frames from index ``start`` on (use it as a context manager)."""
        return FrameReader(self, start, background)

    def _load_or_skip(self, ref: FrameRef) -> StereoFrame | None:
        try:
            return self.load(ref)
        except InputError as exc:
            if not self.skip_unreadable:
                raise
            log.warning("skipping frame %d: %s", ref.index, exc)
            return None


class FrameReader:
    """The frames of a sequence from one index on, with a read-ahead of the next pair that the caller starts.

    Iterating yields the frames in order (unreadable ones skipped or raised as the sequence says). After
    :meth:`read_ahead`, the next pair is read and rectified in a background thread (OpenCV releases the GIL while
    decoding and remapping) and the next step waits for it; without it the next step reads the pair itself.
    A caller whose own work is multi-threaded calls :meth:`read_ahead` when it enters a single-threaded phase,
    so that the read runs on an idle core instead of competing with that work. At most one pair is held in
    advance, so memory stays bounded.

    Args:
        seq: the sequence.
        start: first frame index.
        background: False reads every pair in the calling thread (:meth:`read_ahead` does nothing).
    """

    def __init__(self, seq: Sequence, start: int = 0, background: bool = True) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._seq = seq
        self._refs = seq.frames[start:]
        self._next = 0  # position in _refs of the next pair to yield
        self._pending: Future[StereoFrame | None] | None = None
        self._pool = ThreadPoolExecutor(max_workers=1) if background else None

    def __enter__(self) -> FrameReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the background thread (waits for a read in progress)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def read_ahead(self, then: Callable[[StereoFrame], object] | None = None) -> None:
        """Start reading the next pair in the background (no-op at the end or when one is already pending).

        Args:
            then: called with the pair in the background thread once it is read (the runner starts the next
                pair's right-image detection this way); its errors are raised when the pair is asked for.
        """
        if self._pool is not None and self._pending is None and self._next < len(self._refs):
            ref = self._refs[self._next]

            def load() -> StereoFrame | None:
                frame = self._seq._load_or_skip(ref)
                if frame is not None and then is not None:
                    then(frame)
                return frame

            self._pending = self._pool.submit(load)

    def __iter__(self) -> Iterator[StereoFrame]:
        while self._next < len(self._refs):
            pending, self._pending = self._pending, None
            ref = self._refs[self._next]
            self._next += 1
            frame = pending.result() if pending is not None else self._seq._load_or_skip(ref)
            if frame is not None:
                yield frame


# ---------------------------------------------------------------------- layout detection


def detect_layout(path: Path) -> str:
    """The layout of a sequence folder, or raise :class:`SequenceError` listing the supported ones."""
    if not path.exists():
        raise SequenceError(path, "folder not found")
    if not path.is_dir():
        raise SequenceError(path, "not a folder")
    if (path / "sequence.yaml").is_file():
        return "vision_submaps"
    if (path / "mav0" / "cam0").is_dir() or (path / "cam0" / "data.csv").is_file():
        return "euroc"
    if (path / "image_0").is_dir() and (path / "times.txt").is_file():
        return "kitti"
    raise SequenceError(path, f"unknown sequence layout; supported: {_LAYOUT_HELP}")


def open_sequence(path: str | Path, skip_unreadable: bool = False) -> Sequence:
    """Open a stereo sequence, detecting its layout.

    Args:
        path: the sequence folder (for EuRoC, the folder holding ``mav0``, or ``mav0`` itself).
        skip_unreadable: skip unreadable images with a warning instead of failing on them.

    Raises:
        SequenceError: unknown layout, no usable frames, or inconsistent files.
        CalibrationError: the calibration is malformed.
    """
    path = Path(path)
    layout = detect_layout(path)
    reader = {"euroc": _open_euroc, "kitti": _open_kitti, "vision_submaps": _open_project}[layout]
    seq = reader(path)
    seq.skip_unreadable = skip_unreadable
    if not seq.frames:
        raise SequenceError(path, "no stereo pairs found" + (f" ({seq.skipped[0]})" if seq.skipped else ""))
    for note in seq.skipped:
        log.warning("%s", note)
    return seq


#: Left and right timestamps that differ by at most this fraction of the frame period belong to one pair.
PAIR_TOLERANCE_FRAC = 0.1


def nearest_index(sorted_values: ArrayLike, queries: ArrayLike) -> NDArray[np.intp]:
    """For each query, the index of the nearest of ``sorted_values`` (increasing, at least one value)."""
    v, q = np.asarray(sorted_values), np.asarray(queries)
    k = np.searchsorted(v, q)
    lo, hi = np.clip(k - 1, 0, v.size - 1), np.clip(k, 0, v.size - 1)
    return np.where(np.abs(v[lo] - q) <= np.abs(v[hi] - q), lo, hi)


def _nearest_pairs(left: list[int], right: list[int], tol: int) -> list[tuple[int, int]]:
    """Mutually nearest (left, right) timestamps at most ``tol`` apart (both lists sorted)."""
    if not left or not right or tol <= 0:
        return []
    lt, rt = np.asarray(left, dtype=np.int64), np.asarray(right, dtype=np.int64)
    to_r, to_l = nearest_index(rt, lt), nearest_index(lt, rt)
    return [
        (int(lt[i]), int(rt[j]))
        for i, j in enumerate(to_r)
        if to_l[j] == i and abs(int(rt[j]) - int(lt[i])) <= tol
    ]


def _pair_by_timestamp(
    path: Path, left: dict[int, Path], right: dict[int, Path], scale_s: float
) -> tuple[list[FrameRef], list[str]]:
    """Pair left/right images by timestamp; report unpaired and missing files.

    Equal timestamps pair first (hardware-triggered rigs stamp both images alike). The others pair with their
    mutually nearest partner when the two differ by at most ``PAIR_TOLERANCE_FRAC`` of the frame period (the
    median step of the left timestamps): two cameras stamped separately differ by a little every frame, and a
    neighbouring frame is ten times farther away, so nothing is mis-paired. The pair takes the left image's
    timestamp.
    """
    notes = []
    stamps_l = sorted(left)
    period = int(np.median(np.diff(stamps_l))) if len(stamps_l) > 1 else 0
    exact = set(left) & set(right)
    near = _nearest_pairs(
        sorted(set(left) - exact), sorted(set(right) - exact), int(PAIR_TOLERANCE_FRAC * period)
    )
    if near:
        worst = max(abs(r - lft) for lft, r in near) * scale_s
        log.info(
            "%s: %d pair(s) matched by nearest timestamp (left and right differ by up to %.3g ms)",
            path,
            len(near),
            1e3 * worst,
        )
    right = dict(right)
    for lft, r in near:
        right[lft] = right.pop(r)
    only_left = sorted(set(left) - set(right))
    only_right = sorted(set(right) - set(left))
    if only_left:
        notes.append(
            f"{path}: {len(only_left)} left image(s) without a right partner skipped (first at t={only_left[0]})"
        )
    if only_right:
        notes.append(
            f"{path}: {len(only_right)} right image(s) without a left partner skipped (first at t={only_right[0]})"
        )
    frames: list[FrameRef] = []
    missing: list[Path] = []
    for stamp in sorted(set(left) & set(right)):
        lp, rp = left[stamp], right[stamp]
        absent = [p for p in (lp, rp) if not p.is_file()]
        if absent:
            missing.extend(absent)
            continue
        frames.append(FrameRef(len(frames), stamp * scale_s, lp, rp))
    if missing:
        notes.append(
            f"{path}: {len(missing)} listed image file(s) do not exist and were skipped (first: {missing[0]})"
        )
    return frames, notes


# ---------------------------------------------------------------------- EuRoC / ASL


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


def _open_euroc(path: Path) -> Sequence:
    mav0 = path / "mav0" if (path / "mav0").is_dir() else path
    cams = [mav0 / "cam0", mav0 / "cam1"]
    for cam in cams:
        if not (cam / "sensor.yaml").is_file():
            raise SequenceError(cam, "sensor.yaml not found (needed for the calibration)")
    rig = read_euroc_rig(cams[0] / "sensor.yaml", cams[1] / "sensor.yaml")
    frames, notes = _pair_by_timestamp(
        path, _read_euroc_list(cams[0] / "data.csv"), _read_euroc_list(cams[1] / "data.csv"), 1e-9
    )
    data = yaml.safe_load(
        "\n".join(l for l in (cams[0] / "sensor.yaml").read_text().splitlines() if not l.startswith("%"))
    )
    T_BS = np.asarray(data["T_BS"]["data"], dtype=np.float64).reshape(4, 4)
    gt = _read_euroc_groundtruth(mav0, path if mav0 != path else path.parent, T_BS)
    return Sequence(path, "euroc", rig, frames, gt, notes, name=path.name)


# ---------------------------------------------------------------------- KITTI odometry


def _open_kitti(path: Path) -> Sequence:
    times_path = path / "times.txt"
    try:
        times = np.loadtxt(times_path, ndmin=1)
    except ValueError:
        raise SequenceError(times_path, "expected one timestamp in seconds per line") from None
    left = sorted((path / "image_0").glob("*.png"))
    right_dir = path / "image_1"
    if not right_dir.is_dir():
        raise SequenceError(right_dir, "right image folder image_1 not found")
    notes = []
    if len(left) != len(times):
        notes.append(
            f"{times_path}: {len(times)} timestamps but {len(left)} left images; using the first {min(len(left), len(times))}"
        )
    frames: list[FrameRef] = []
    missing = 0
    for lp, t in zip(left, times, strict=False):
        rp = right_dir / lp.name
        if not rp.is_file():
            missing += 1
            continue
        frames.append(FrameRef(len(frames), float(t), lp, rp))
    if missing:
        notes.append(f"{right_dir}: {missing} left image(s) without a right partner skipped")
    if not frames:
        raise SequenceError(path, "no stereo pairs in image_0/ and image_1/")
    first = read_image(frames[0].left_path)
    rig = read_kitti_rig(path / "calib.txt", (first.shape[1], first.shape[0]))
    gt = None
    for cand in (path / "poses.txt", path.parent.parent / "poses" / f"{path.name}.txt"):
        if cand.is_file():
            try:
                rows = np.loadtxt(cand, ndmin=2)
            except ValueError:
                raise SequenceError(cand, "poses must be 12 numbers per line (row-major 3x4)") from None
            if rows.shape[1] != 12:
                raise SequenceError(cand, f"poses must be 12 numbers per line, got {rows.shape[1]}")
            n = min(len(rows), len(times))
            poses = np.tile(np.eye(4), (n, 1, 1))
            poses[:, :3, :] = rows[:n].reshape(n, 3, 4)
            gt = GroundTruth(np.asarray(times, dtype=np.float64)[:n], poses, cand)
            break
    return Sequence(path, "kitti", rig, frames, gt, notes, name=path.name)


# ---------------------------------------------------------------------- project layout


def read_sequence_yaml(path: Path) -> dict[str, object]:
    """Read and check ``sequence.yaml`` of the project layout."""
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SequenceError(path, f"not valid YAML ({exc})") from None
    if not isinstance(meta, dict) or meta.get("layout") != "vision_submaps":
        raise SequenceError(path, "expected a mapping with 'layout: vision_submaps'")
    return meta


def _open_project(path: Path) -> Sequence:
    meta = read_sequence_yaml(path / "sequence.yaml")
    rig = read_rig(path / str(meta.get("rig", "rig.yaml")))
    rows = read_csv(path / "frames.csv", required=("frame", "timestamp_s", "left", "right"))
    frames: list[FrameRef] = []
    missing: list[Path] = []
    for k, row in enumerate(rows, start=2):
        try:
            t = float(row["timestamp_s"])
        except ValueError:
            raise SequenceError(
                path / "frames.csv", f"line {k}: timestamp_s '{row['timestamp_s']}' is not a number"
            ) from None
        lp, rp = path / row["left"], path / row["right"]
        if not lp.is_file() or not rp.is_file():
            missing.append(lp if not lp.is_file() else rp)
            continue
        frames.append(FrameRef(len(frames), t, lp, rp))
    notes = []
    if missing:
        notes.append(
            f"{path / 'frames.csv'}: {len(missing)} listed image file(s) do not exist and were skipped (first: {missing[0]})"
        )
    stamps = [f.timestamp_s for f in frames]
    if any(b <= a for a, b in zip(stamps, stamps[1:], strict=False)):
        raise SequenceError(path / "frames.csv", "timestamps are not strictly increasing")
    gt = None
    gt_path = path / "groundtruth" / "poses.tum"
    if gt_path.is_file():
        gt_times, gt_poses = read_tum(gt_path)
        gt = GroundTruth(gt_times, gt_poses, gt_path)
    return Sequence(path, "vision_submaps", rig, frames, gt, notes, name=str(meta.get("name", path.name)))


def import_image_folders(
    left_dir: str | Path,
    right_dir: str | Path,
    rig_path: str | Path,
    out_dir: str | Path,
    rate_hz: float = 20.0,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write a sequence in the project's layout from a folder of left and a folder of right images.

    The images of each folder are taken in file-name order and paired by position (``left_0001.png`` with
    ``right_0001.png``, or equal names); the two folders must hold the same number of images. Frame ``k`` gets
    the timestamp ``k / rate_hz``. The rig (any format :func:`vision_submaps.camera.rig.read_any_rig` reads, e.g. the
    file ``vision-submaps calibrate`` writes) is copied in; raw images with a raw rig give a sequence that
    ``run`` rectifies on the fly.

    Args:
        left_dir: folder of left images.
        right_dir: folder of right images.
        rig_path: the stereo rig of these images.
        out_dir: the sequence folder to write.
        rate_hz: frame rate, Hz.
        overwrite: replace ``out_dir`` if it exists.
        progress: called with (pairs written, total).

    Returns:
        The written folder.

    Raises:
        SequenceError: a folder is missing or empty, the counts differ, or an image does not fit the rig.
        CalibrationError: the rig cannot be read.
    """
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise SequenceError(Path(out_dir), f"the frame rate must be a positive number of Hz, got {rate_hz}")
    folders = [Path(left_dir), Path(right_dir)]
    images = []
    for folder in folders:
        if not folder.is_dir():
            raise SequenceError(folder, "folder not found")
        listed = list_images(folder)
        if not listed:
            raise SequenceError(folder, "no images in this folder")
        images.append(listed)
    left, right = images
    if len(left) != len(right):
        more = 0 if len(left) > len(right) else 1
        raise SequenceError(
            folders[more],
            f"{len(images[more])} images but {len(images[1 - more])} in {folders[1 - more]}: the two folders must "
            f"hold the same pairs (first extra file: {images[more][len(images[1 - more])].name})",
        )
    first = read_image(left[0])
    rig = read_any_rig(rig_path, image_size=(first.shape[1], first.shape[0]))
    with SequenceWriter(out_dir, rig, rate_hz=rate_hz, overwrite=overwrite) as writer:
        for k, (lp, rp) in enumerate(zip(left, right, strict=True)):
            img_l, img_r = read_image(lp), read_image(rp)
            for path, img in ((lp, img_l), (rp, img_r)):
                problem = rig.image_size_problem(img.shape[1], img.shape[0])
                if problem is not None:
                    raise SequenceError(path, problem)
            writer.add(k / rate_hz, img_l, img_r)
            if progress is not None:
                progress(k + 1, len(left))
    return writer.out_dir


# ---------------------------------------------------------------------- writing the project layout


class SequenceWriter:
    """Write a sequence in the project's layout; the folder appears only when :meth:`close` succeeds.

    Frames are written into a hidden sibling folder (:class:`~vision_submaps.core.formats.StagedFolder`) that is
    renamed at the end, so an interrupted write never leaves a folder that looks complete; used as a context
    manager, a block that raises leaves nothing behind.

    Example:
        >>> with SequenceWriter(out, rig, name="copy") as w:  # doctest: +SKIP
        ...     for frame in seq:
        ...         w.add(frame.timestamp_s, frame.left, frame.right)

    Raises:
        OutputError: ``out_dir`` exists and ``overwrite`` is False, or cannot be written.
    """

    def __init__(
        self,
        out_dir: str | Path,
        rig: StereoRig,
        name: str = "",
        rate_hz: float | None = None,
        overwrite: bool = False,
        extra_meta: dict[str, object] | None = None,
    ) -> None:
        self.out_dir = Path(out_dir)
        self._stage = StagedFolder(self.out_dir, overwrite)
        (self.root / "left").mkdir()
        (self.root / "right").mkdir()
        self.rig = rig
        self.name = name or self.out_dir.name
        self.rate_hz = rate_hz
        self.extra_meta = extra_meta or {}
        self.rows: list[tuple[int, str, str, str]] = []

    @property
    def root(self) -> Path:
        """The folder being written (files for ``groundtruth/`` may be added here before :meth:`close`)."""
        return self._stage.path

    def add(self, timestamp_s: float, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> int:
        """Append one stereo pair; returns its frame index."""
        k = len(self.rows)
        name = f"{k:06d}.png"
        write_image(self.root / "left" / name, left)
        write_image(self.root / "right" / name, right)
        self.rows.append((k, f"{timestamp_s:.9f}", f"left/{name}", f"right/{name}"))
        return k

    def close(self) -> Path:
        """Write ``frames.csv``, ``rig.yaml`` and ``sequence.yaml`` and move the folder into place."""
        write_csv(self.root / "frames.csv", ("frame", "timestamp_s", "left", "right"), self.rows)
        write_rig(self.root / "rig.yaml", self.rig)
        meta: dict[str, object] = {
            "layout": "vision_submaps",
            "name": self.name,
            "rig": "rig.yaml",
            "rectified": bool(self.rig.is_rectified),
            "n_frames": len(self.rows),
        }
        if self.rate_hz is not None:
            meta["rate_hz"] = float(self.rate_hz)
        meta.update(self.extra_meta)
        (self.root / "sequence.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
        return self._stage.commit()

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self._stage.discard()


# ---------------------------------------------------------------------- writing the EuRoC / ASL layout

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
    """Write a sequence in the EuRoC/ASL layout, with its ground truth; readable again by :func:`open_sequence`.

    The rig goes to the two ``sensor.yaml`` files (:func:`~vision_submaps.camera.rig.write_euroc_rig`: the body frame
    is the left camera, cam0's ``T_BS`` is the identity and cam1's is ``T_left_right``; ``rate_hz`` is the
    median rate of the timestamps). The raw images are written as stored (PNG files are copied byte for byte,
    other formats re-encoded as PNG), and ``sensor.yaml`` holds the raw rig, so the EuRoC reader rectifies
    exactly as the source's reader does (an ideal rectified rig stays a pass-through). Output::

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
        seq: the source sequence (any layout :func:`open_sequence` reads).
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
    import shutil

    from vision_submaps.core.geometry import matrix_to_quat_xyzw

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
                write_csv(
                    cam / "data.csv", ("#timestamp [ns]", "filename"), [(ns, f"{ns}.png") for ns in stamps_ns]
                )
            gt = seq.groundtruth
            if gt is not None:
                rows = []
                for t, T in zip(gt.timestamps_s, gt.T_world_cam, strict=True):
                    qx, qy, qz, qw = matrix_to_quat_xyzw(T[:3, :3])
                    rows.append(
                        [round(float(t) * 1e9), *(float(v) for v in (*T[:3, 3], qw, qx, qy, qz))] + [0.0] * 9
                    )
                write_csv(mav0 / "state_groundtruth_estimate0" / "data.csv", EUROC_GROUNDTRUTH_COLUMNS, rows)
            if areas.is_file() and not seq.skipped:
                shutil.copyfile(areas, stage.path / "areas.csv")
    except OSError as exc:
        raise OutputError(out, f"cannot write the EuRoC sequence ({exc})") from exc
    log.info("wrote %d stereo pairs in the EuRoC layout to %s", len(seq), out)
    return out
