"""File formats in one place: images, TUM trajectories, PLY point clouds, simple CSV tables, JSON.

Every reader raises :class:`~vision_submaps.core.errors.InputError` naming the file and what was expected; every
writer writes to a temporary file first and renames it, so an interrupted write never leaves a truncated file
that looks complete. Whole folders (sequences) are built the same way, with :class:`StagedFolder`.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import uuid
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from .errors import InputError, OutputError
from .geometry import matrix_to_quat_xyzw, quat_xyzw_to_matrix, se3

Array = NDArray[np.float64]


def _atomic_path(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


class StagedFolder:
    """A folder built in a hidden sibling ``.<name>.partial-<random>`` and moved into place when complete.

    An interrupted or failed write never leaves a folder that looks complete at ``out_dir``; an existing
    ``out_dir`` is replaced only once the new one is ready. Used as a context manager, the folder is moved
    into place when the block ends normally and removed when it raises; or call :meth:`commit` /
    :meth:`discard` directly.

    Example:
        >>> with StagedFolder(out, overwrite=True) as stage:  # doctest: +SKIP
        ...     (stage.path / "frames.csv").write_text("...")

    Raises:
        OutputError: ``out_dir`` exists and ``overwrite`` is False, or the folder cannot be created.
    """

    def __init__(self, out_dir: str | Path, overwrite: bool = False) -> None:
        self.out_dir = Path(out_dir)
        if self.out_dir.exists() and not overwrite:
            raise OutputError(self.out_dir, "output folder exists (use --overwrite to replace it)")
        #: The folder being written.
        self.path = self.out_dir.with_name(f".{self.out_dir.name}.partial-{uuid.uuid4().hex[:8]}")
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(self.path, f"cannot create folder ({exc})") from exc

    def commit(self) -> Path:
        """Move the folder to ``out_dir`` (replacing what is there) and return ``out_dir``.

        Raises:
            OutputError: the folder cannot be moved into place (it is then removed).
        """
        try:
            if self.out_dir.exists():
                trash = self.out_dir.with_name(f".{self.out_dir.name}.old-{uuid.uuid4().hex[:8]}")
                self.out_dir.rename(trash)
                shutil.rmtree(trash, ignore_errors=True)
            self.path.rename(self.out_dir)
        except OSError as exc:
            self.discard()
            raise OutputError(self.out_dir, f"cannot move the written folder into place ({exc})") from exc
        return self.out_dir

    def discard(self) -> None:
        """Remove the folder being written."""
        shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> StagedFolder:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


# ---------------------------------------------------------------------- images


#: File suffixes read as images (lower case).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


def list_images(folder: Path) -> list[Path]:
    """The image files of ``folder`` (:data:`IMAGE_SUFFIXES`), sorted by name."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def read_image(path: str | Path, grey: bool = True) -> NDArray[np.uint8]:
    """Read an 8-bit image (grey by default).

    Raises:
        InputError: the file does not exist or cannot be decoded.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "image file not found")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        raise InputError(path, "unreadable or corrupt image")
    if img.dtype != np.uint8:
        # 16-bit images are scaled to 8 bits; the front end works on 8-bit intensities.
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
    return img  # type: ignore[return-value]


def write_image(path: str | Path, image: NDArray[np.uint8]) -> Path:
    """Write an image; the format follows the extension (PNG recommended: lossless)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise InputError(path, "cannot encode image")
    tmp = _atomic_path(path)
    tmp.write_bytes(buf.tobytes())
    tmp.replace(path)
    return path


# ---------------------------------------------------------------------- TUM trajectories


def read_tum(path: str | Path) -> tuple[Array, NDArray[np.float64]]:
    """Read a TUM trajectory ``t tx ty tz qx qy qz qw`` (``#`` comments allowed, space or comma separated).

    Returns:
        ``(timestamps_s (M,), T_world_cam (M, 4, 4))``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "trajectory file not found")
    rows = []
    for k, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 8:
            raise InputError(path, f"line {k}: expected 8 values 't tx ty tz qx qy qz qw', got {len(parts)}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise InputError(path, f"line {k}: not numeric") from None
    data = np.array(rows, dtype=np.float64).reshape(-1, 8)
    if not np.all(np.isfinite(data)):
        raise InputError(path, "non-finite values")
    poses = (
        np.stack([se3(quat_xyzw_to_matrix(r[4:8]), r[1:4]) for r in data])
        if len(data)
        else np.zeros((0, 4, 4))
    )
    return data[:, 0].copy(), poses


def format_tum_line(t_s: float, T_world_cam: Array) -> str:
    """One TUM line (no newline) for a pose."""
    q = matrix_to_quat_xyzw(T_world_cam[:3, :3])
    p = T_world_cam[:3, 3]
    return f"{t_s:.9f} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}"


def write_tum(path: str | Path, timestamps_s: Sequence[float] | Array, T_world_cam: Iterable[Array]) -> Path:
    """Write a TUM trajectory ``t tx ty tz qx qy qz qw`` (seconds, metres)."""
    path = Path(path)
    tmp = _atomic_path(path)
    with tmp.open("w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw\n")
        for t, T in zip(timestamps_s, T_world_cam, strict=True):
            f.write(format_tum_line(float(t), np.asarray(T)) + "\n")
    tmp.replace(path)
    return path


# ---------------------------------------------------------------------- PLY


def write_ply(
    path: str | Path,
    points_m: Array,
    colors_rgb: NDArray[np.uint8] | None = None,
    scalars: dict[str, NDArray[Any]] | None = None,
) -> Path:
    """Write a binary little-endian PLY point cloud.

    Args:
        path: output file.
        points_m: (N, 3) float positions.
        colors_rgb: optional (N, 3) uint8 colours.
        scalars: optional extra per-vertex int or float properties, e.g. ``{"landmark_id": ids, "local_map": m}``.
    """
    path = Path(path)
    P = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    n = len(P)
    fields: list[tuple[str, str]] = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if colors_rgb is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    scalars = scalars or {}
    for name, values in scalars.items():
        fields.append((name, "<i8" if np.issubdtype(np.asarray(values).dtype, np.integer) else "<f8"))
    arr = np.zeros(n, dtype=fields)
    arr["x"], arr["y"], arr["z"] = P[:, 0], P[:, 1], P[:, 2]
    if colors_rgb is not None:
        C = np.asarray(colors_rgb, dtype=np.uint8).reshape(-1, 3)
        arr["red"], arr["green"], arr["blue"] = C[:, 0], C[:, 1], C[:, 2]
    for name, values in scalars.items():
        arr[name] = np.asarray(values).reshape(-1)
    ply_type = {"<f8": "double", "u1": "uchar", "<i8": "int"}
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property {ply_type[t]} {name}" for name, t in fields]
    header.append("end_header")
    # PLY has no int64; ids are written as int32 (landmark ids stay far below 2^31).
    out_fields = [(name, "<i4" if t == "<i8" else t) for name, t in fields]
    tmp = _atomic_path(path)
    with tmp.open("wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(arr.astype(out_fields).tobytes())
    tmp.replace(path)
    return path


def read_ply(path: str | Path) -> dict[str, NDArray[Any]]:
    """Read a PLY written by :func:`write_ply` (binary little-endian, one vertex element); columns by name."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "PLY file not found")
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply") or end < 0:
        raise InputError(path, "not a PLY file")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise InputError(path, "only binary little-endian PLY is supported")
    np_type = {"double": "<f8", "float": "<f4", "uchar": "u1", "int": "<i4"}
    fields, n = [], 0
    for line in header:
        parts = line.split()
        if parts[:2] == ["element", "vertex"]:
            n = int(parts[2])
        elif parts and parts[0] == "property":
            fields.append((parts[2], np_type[parts[1]]))
    arr = np.frombuffer(data[end + len(b"end_header\n") :], dtype=fields, count=n)
    return {name: np.array(arr[name]) for name, _ in fields}


# ---------------------------------------------------------------------- CSV and JSON


def read_csv(path: str | Path, required: Sequence[str] = ()) -> list[dict[str, str]]:
    """Read a CSV with a header row into a list of dicts; ``required`` columns must exist.

    Lines starting with ``#`` are comments, except a first one that holds several columns: that is the header
    with a ``#`` in front, as EuRoC writes it (``#timestamp [ns],filename``).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file not found")

    def lines(f: Iterable[str]) -> Iterator[str]:
        first = True
        for line in f:
            if not line.strip():
                continue
            if not line.startswith("#") or (first and "," in line):
                yield line
            first = False

    with path.open(newline="") as f:
        reader = csv.DictReader(lines(f))
        if reader.fieldnames is None:
            raise InputError(path, "empty CSV file (no header)")
        names = [n.strip().lstrip("#") for n in reader.fieldnames]
        missing = [c for c in required if c not in names]
        if missing:
            raise InputError(path, f"missing column(s) {', '.join(missing)} (has {', '.join(names)})")
        return [
            {k.strip().lstrip("#"): (v or "").strip() for k, v in row.items() if k is not None}
            for row in reader
        ]


def write_csv(path: str | Path, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV table with a header row."""
    path = Path(path)
    tmp = _atomic_path(path)
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for row in rows:
            w.writerow(row)
    tmp.replace(path)
    return path


def write_json(path: str | Path, data: Any) -> Path:
    """Write JSON (indented, numpy scalars and arrays converted)."""

    def default(o: Any) -> Any:
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"not JSON serialisable: {type(o).__name__}")

    path = Path(path)
    tmp = _atomic_path(path)
    tmp.write_text(json.dumps(data, indent=2, default=default) + "\n")
    tmp.replace(path)
    return path


def read_json(path: str | Path) -> Any:
    """Read a JSON file, with a clear error when it is missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file not found")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(path, f"malformed JSON ({exc.msg} at line {exc.lineno})") from None


# ---------------------------------------------------------------------- per-frame stereo landmarks (cache)


def write_landmarks_npz(
    path: str | Path,
    landmarks: Any,
    n_regions: int,
    t_frontend_ms: float,
    scan_m: Any = None,
    keypoints: Any = None,
    thumbnail: Any = None,
) -> Path:
    """Store one frame's front-end output as a compressed ``.npz``.

    Args:
        path: the file.
        landmarks: the :class:`~vision_submaps.core.types.StereoLandmarks` (all fields are stored).
        n_regions: number of left-image regions.
        t_frontend_ms: front-end time, milliseconds.
        scan_m: optional (M, 3) range scan of :meth:`vision_submaps.areas.freespace.RangeScanner.scan`.
        keypoints: optional :class:`~vision_submaps.core.types.StereoKeypoints` (stored as ``keypoint_*``).
        thumbnail: optional :class:`~vision_submaps.core.types.Thumbnail` (stored as ``thumbnail_*``).
    """
    path = Path(path)
    tmp = _atomic_path(path).with_suffix(".npz")
    arrays = {name: getattr(landmarks, name) for name in landmarks.__dataclass_fields__}
    if scan_m is not None:
        arrays["range_scan_m"] = np.asarray(scan_m, dtype=np.float64).reshape(-1, 3)
    if keypoints is not None:
        arrays["keypoint_z_px"] = keypoints.z_px
        arrays["keypoint_descriptor"] = keypoints.descriptor
    if thumbnail is not None:
        arrays["thumbnail_image"] = thumbnail.image
        arrays["thumbnail_scale"] = np.array([thumbnail.scale_x, thumbnail.scale_y])
    np.savez_compressed(tmp, n_regions=np.int64(n_regions), t_frontend_ms=np.float64(t_frontend_ms), **arrays)
    tmp.replace(path)
    return path


def read_landmarks_npz(path: str | Path) -> tuple[Any, int, float, Any, Any, Any]:
    """Read what :func:`write_landmarks_npz` wrote: (landmarks, n_regions, t_frontend_ms, scan_m or None,
    keypoints or None, thumbnail or None)."""
    from .types import StereoKeypoints, StereoLandmarks, Thumbnail

    path = Path(path)
    try:
        with np.load(path) as data:
            fields = {name: data[name] for name in StereoLandmarks.__dataclass_fields__}
            scan = data["range_scan_m"] if "range_scan_m" in data.files else None
            kp = (
                StereoKeypoints(data["keypoint_z_px"], data["keypoint_descriptor"])
                if "keypoint_z_px" in data.files
                else None
            )
            thumb = (
                Thumbnail(data["thumbnail_image"], *(float(v) for v in data["thumbnail_scale"]))
                if "thumbnail_image" in data.files
                else None
            )
            landmarks = StereoLandmarks(**fields)
            return landmarks, int(data["n_regions"]), float(data["t_frontend_ms"]), scan, kp, thumb
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(path, f"not a landmark cache file ({exc})") from None
