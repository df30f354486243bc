"""Optional export of a run to a Rerun recording (``.rrd``), for browsing it in the Rerun viewer.

Needs the ``viewer`` extra (``pip install "vision-submaps[viewer]"``, i.e. ``rerun-sdk``); the rest of the
package never imports rerun. A :class:`RerunRecorder` writes one ``.rrd`` file; open it with ``rerun FILE.rrd``.

Entities (world = the first rectified left camera, OpenCV axes: x right, y down, z forward):

* ``world/camera``: the rectified left camera pose ``T_world_cam`` (:class:`rerun.Transform3D`);
* ``world/camera/image``: its pinhole model (rectified ``K``), the left image and, under ``ellipses``, the
  region landmarks drawn as closed polylines, green when matched to the map, orange when not;
* ``world/trajectory/<chunk>``: the camera centres so far as line strips coloured by local map;
* ``world/landmarks``: the landmark positions of all local maps, coloured by local map;
* ``world/new_areas``: the camera centres at which a new area was detected;
* ``metrics/ncut``, ``metrics/lambda2``: the spectral split's Ncut value (Eq. (5)) and second smallest eigenvalue of
  the generalised problem L v = λ D v (Eq. (2)) per frame; ``metrics/landmarks``, ``metrics/matched``: region counts;
* ``events``: a text log entry per new area.

Two time lines: ``frame`` (the frame index, a sequence) and ``time`` (the frame timestamp, seconds; shown as a
date when the first timestamp looks like Unix time, as in EuRoC recordings, else as a duration).

The per-frame cost is kept small (the pipeline targets 15 fps): images are JPEG-encoded with OpenCV, the
trajectory is logged in chunks of bounded length so that a frame only re-logs the open chunk, and the pinhole
is logged only when the camera matrix or the image size changes.
"""

from __future__ import annotations

import importlib
import logging
import math
from pathlib import Path
from types import ModuleType, TracebackType
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError, OutputError

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

# A stable palette for local maps (Tableau 10), indexed by ``local_map % 10``; negative ids are grey.
LOCAL_MAP_PALETTE: NDArray[np.uint8] = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)
UNASSIGNED_COLOR: NDArray[np.uint8] = np.array([90, 90, 90], dtype=np.uint8)  # landmarks with local map < 0
MATCHED_COLOR: tuple[int, int, int] = (60, 220, 90)  # ellipse of a region matched to the map (RGB)
UNMATCHED_COLOR: tuple[int, int, int] = (255, 150, 20)  # ellipse of a region not matched (RGB)
NEW_AREA_COLOR: tuple[int, int, int] = (230, 30, 30)  # new-area markers in 3D (RGB)
ABSOLUTE_TIME_MIN_S = (
    1e8  # frame timestamps above this (1973 as Unix time) are logged as dates, not durations
)
TRAJECTORY_CHUNK_FRAMES = 64  # frames per trajectory line strip; bounds the per-frame re-logging cost


def local_map_colors(local_map: NDArray[np.integer[Any]]) -> NDArray[np.uint8]:
    """RGB colours of local map ids from :data:`LOCAL_MAP_PALETTE`.

    Args:
        local_map: (N,) integer local map ids; negative ids mean "no local map".

    Returns:
        (N, 3) uint8 RGB colours; the same id always gets the same colour.
    """
    ids = np.asarray(local_map, dtype=np.int64).reshape(-1)
    out = LOCAL_MAP_PALETTE[np.mod(ids, len(LOCAL_MAP_PALETTE))]
    out[ids < 0] = UNASSIGNED_COLOR
    return out


def ellipse_polylines(
    center_px: NDArray[np.floating[Any]],
    major_px: NDArray[np.floating[Any]],
    minor_px: NDArray[np.floating[Any]],
    angle_deg: NDArray[np.floating[Any]],
    n: int = 32,
) -> Array:
    """Closed polylines sampling ellipses given by centre, semi-axes and major-axis angle.

    The ellipse ``k`` is ``{c_k + a_k cos(t) u_k + b_k sin(t) v_k}`` with ``u_k = (cos θ_k, sin θ_k)`` the
    major-axis direction in image coordinates (x right, y down, θ measured from the x axis, as in
    :class:`vision_submaps.core.types.StereoLandmarks`) and ``v_k = (-sin θ_k, cos θ_k)``. Every point satisfies
    ``((p - c)·u / a)² + ((p - c)·v / b)² = 1``.

    Args:
        center_px: (N, 2) ellipse centres (x, y), pixels.
        major_px: (N,) semi-major axis lengths, pixels.
        minor_px: (N,) semi-minor axis lengths, pixels.
        angle_deg: (N,) major-axis angles from the image x axis, degrees.
        n: number of distinct samples per ellipse (>= 3).

    Returns:
        (N, n + 1, 2) float64 polyline vertices, pixels; the last vertex repeats the first (closed).

    Raises:
        ConfigError: if ``n < 3`` or the array shapes disagree.
    """
    if n < 3:
        raise ConfigError(f"ellipse_polylines: n must be >= 3, got {n}")
    c = np.asarray(center_px, dtype=np.float64)
    a = np.asarray(major_px, dtype=np.float64).reshape(-1)
    b = np.asarray(minor_px, dtype=np.float64).reshape(-1)
    th = np.radians(np.asarray(angle_deg, dtype=np.float64).reshape(-1))
    if c.ndim != 2 or c.shape[1] != 2 or not (c.shape[0] == a.shape[0] == b.shape[0] == th.shape[0]):
        raise ConfigError(
            f"ellipse_polylines: expected center (N, 2) and (N,) axes/angles, got {c.shape}, {a.shape}, {b.shape}, {th.shape}"
        )
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    t[-1] = 0.0  # close exactly, without the rounding of cos(2π)
    ca, sa = np.cos(t)[None, :] * a[:, None], np.sin(t)[None, :] * b[:, None]  # (N, n+1)
    cos_th, sin_th = np.cos(th)[:, None], np.sin(th)[:, None]
    out = np.empty((c.shape[0], n + 1, 2), dtype=np.float64)
    out[:, :, 0] = c[:, 0:1] + ca * cos_th - sa * sin_th
    out[:, :, 1] = c[:, 1:2] + ca * sin_th + sa * cos_th
    return out


def _import_rerun() -> ModuleType:
    """The ``rerun`` module, or a :class:`ConfigError` naming the extra that provides it."""
    try:
        return importlib.import_module("rerun")
    except ImportError as exc:
        raise ConfigError(
            'the Rerun export needs the optional dependency rerun-sdk: pip install "vision-submaps[viewer]"'
        ) from exc


class RerunRecorder:
    """Writes a run to a Rerun ``.rrd`` file, frame by frame (see the module docstring for the entities).

    Usable as a context manager; :meth:`close` flushes and closes the file.

    Args:
        path: the ``.rrd`` file to write (its folder must exist; an existing file is replaced).
        application_id: the Rerun application id (groups recordings in the viewer).
        image_every: log the left image and its ellipses every ``image_every`` frames (>= 1).
        jpeg_quality: JPEG quality (1..100) of the logged images, or None to log raw grey pixels.
        ellipse_samples: vertices per drawn ellipse (>= 3).

    Raises:
        ConfigError: if rerun-sdk is not installed or a parameter is out of range.
        OutputError: if the file cannot be created.
    """

    def __init__(
        self,
        path: str | Path,
        application_id: str = "vision_submaps",
        image_every: int = 1,
        jpeg_quality: int | None = 90,
        ellipse_samples: int = 24,
    ) -> None:
        if image_every < 1:
            raise ConfigError(f"RerunRecorder: image_every must be >= 1, got {image_every}")
        if jpeg_quality is not None and not 1 <= jpeg_quality <= 100:
            raise ConfigError(f"RerunRecorder: jpeg_quality must be in 1..100 or None, got {jpeg_quality}")
        if ellipse_samples < 3:
            raise ConfigError(f"RerunRecorder: ellipse_samples must be >= 3, got {ellipse_samples}")
        self._rr = _import_rerun()
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise OutputError(self.path, "its folder does not exist")
        self.image_every = image_every
        self.jpeg_quality = jpeg_quality
        self.ellipse_samples = ellipse_samples
        rr = self._rr
        self._rec = rr.RecordingStream(application_id)
        try:
            rr.save(str(self.path), default_blueprint=self._blueprint(), recording=self._rec)
        except Exception as exc:  # rerun raises its own error types for an unwritable file
            raise OutputError(self.path, f"cannot write the Rerun recording ({exc})") from exc
        self._closed = False
        self._pinhole_key: tuple[bytes, int, int] | None = None
        self._chunk_id = 0
        self._chunk_points: list[Array] = []
        self._chunk_map: int | None = None
        self._chunk_frames = 0
        self._new_area_points: list[Array] = []
        self._absolute_time: bool | None = None  # decided at the first frame, kept for the whole recording
        self._log("world", rr.ViewCoordinates.RDF, static=True)
        log.info("recording the run to %s (rerun-sdk %s)", self.path, getattr(rr, "__version__", "?"))

    # -- rerun plumbing (kept small so that the differences between rerun-sdk versions stay here) -----------

    def _blueprint(self) -> Any:
        """A default layout: 3D world, the camera image, the metric plots and the event log."""
        try:
            rrb = importlib.import_module("rerun.blueprint")
            return rrb.Blueprint(
                rrb.Horizontal(
                    rrb.Spatial3DView(origin="world", name="world"),
                    rrb.Vertical(
                        rrb.Spatial2DView(origin="world/camera/image", name="left image"),
                        rrb.TimeSeriesView(origin="metrics", name="metrics"),
                        rrb.TextLogView(origin="events", name="events"),
                    ),
                    column_shares=[3, 2],
                ),
                collapse_panels=False,
            )
        except Exception as exc:  # an older or newer blueprint API: fall back to the viewer's own layout
            log.debug("no default Rerun blueprint (%s)", exc)
            return None

    def _log(self, entity: str, *archetypes: Any, static: bool = False) -> None:
        self._rr.log(entity, *archetypes, static=static, recording=self._rec)

    def _set_time(self, frame: int, timestamp_s: float) -> None:
        rec = self._rec
        if self._absolute_time is None:
            # Recorders such as EuRoC stamp frames with the Unix time; those show as dates, others as durations.
            self._absolute_time = float(timestamp_s) > ABSOLUTE_TIME_MIN_S
        if hasattr(rec, "set_time"):  # rerun-sdk >= 0.23
            rec.set_time("frame", sequence=int(frame))
            if self._absolute_time:
                rec.set_time("time", timestamp=float(timestamp_s))
            else:
                rec.set_time("time", duration=float(timestamp_s))
        else:
            self._rr.set_time_sequence("frame", int(frame), recording=rec)
            self._rr.set_time_seconds("time", float(timestamp_s), recording=rec)

    def _scalar(self, entity: str, value: float) -> None:
        if not math.isfinite(value):
            return  # no decision at this frame: leave a gap rather than a spike
        rr = self._rr
        archetype = rr.Scalars(value) if hasattr(rr, "Scalars") else rr.Scalar(value)  # Scalar before 0.23
        self._log(entity, archetype)

    # -- public API -----------------------------------------------------------------------------------------

    def log_frame(
        self,
        frame: int,
        timestamp_s: float,
        left: NDArray[np.uint8],
        ellipses: tuple[Array, Array, Array, Array],
        matched_mask: NDArray[np.bool_],
        T_world_cam: Array,
        local_map: int,
        ncut: float,
        lambda2: float,
        new_area: bool,
        K: Array,
    ) -> None:
        """Log one processed frame.

        Args:
            frame: frame index (the ``frame`` time line).
            timestamp_s: frame timestamp, seconds (the ``time`` time line).
            left: (H, W) uint8 rectified left image (or (H, W, 3) RGB).
            ellipses: ``(center_px (N, 2), major_px (N,), minor_px (N,), angle_deg (N,))`` of the frame's
                region landmarks in the rectified left image, pixels and degrees.
            matched_mask: (N,) bool, True for regions matched to a map landmark.
            T_world_cam: (4, 4) pose of the rectified left camera in the world, metres.
            local_map: id of the local map the frame belongs to.
            ncut: Ncut value of the spectral split at this frame (Eq. (5)); NaN when none was computed.
            lambda2: second smallest eigenvalue of L v = λ D v (Eq. (2)); NaN when none was computed.
            new_area: True when a new area was detected at this frame.
            K: (3, 3) rectified left camera matrix, pixels.

        Raises:
            ConfigError: if an array has the wrong shape or the recorder is closed.
        """
        if self._closed:
            raise ConfigError(f"RerunRecorder({self.path}): log_frame after close()")
        rr = self._rr
        T = np.asarray(T_world_cam, dtype=np.float64)
        K = np.asarray(K, dtype=np.float64)
        img = np.asarray(left)
        center, major, minor, angle = (np.asarray(x, dtype=np.float64) for x in ellipses)
        matched = np.asarray(matched_mask, dtype=bool).reshape(-1)
        if T.shape != (4, 4) or K.shape != (3, 3):
            raise ConfigError(
                f"RerunRecorder.log_frame: expected T_world_cam (4, 4) and K (3, 3), got {T.shape} and {K.shape}"
            )
        if img.ndim not in (2, 3) or img.dtype != np.uint8:
            raise ConfigError(
                f"RerunRecorder.log_frame: expected a (H, W) uint8 image, got {img.shape} {img.dtype}"
            )
        if matched.shape[0] != center.reshape(-1, 2).shape[0]:
            raise ConfigError(
                f"RerunRecorder.log_frame: matched_mask has {matched.shape[0]} entries for {center.reshape(-1, 2).shape[0]} ellipses"
            )
        self._set_time(frame, timestamp_s)

        # Camera: pose every frame, pinhole only when it changes (it is constant in a run).
        self._log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        height, width = img.shape[:2]
        key = (K.tobytes(), width, height)
        if key != self._pinhole_key:
            self._log("world/camera/image", rr.Pinhole(image_from_camera=K, resolution=[width, height]))
            self._pinhole_key = key

        if frame % self.image_every == 0:
            self._log("world/camera/image", self._image(img))
            polylines = ellipse_polylines(center.reshape(-1, 2), major, minor, angle, self.ellipse_samples)
            colors = np.where(matched[:, None], np.array(MATCHED_COLOR), np.array(UNMATCHED_COLOR)).astype(
                np.uint8
            )
            self._log(
                "world/camera/image/ellipses",
                rr.LineStrips2D(polylines.astype(np.float32), colors=colors, radii=rr.Radius.ui_points(1.0)),
            )

        self._extend_trajectory(T[:3, 3].copy(), int(local_map))
        self._scalar("metrics/ncut", float(ncut))
        self._scalar("metrics/lambda2", float(lambda2))
        self._scalar("metrics/landmarks", float(matched.shape[0]))
        self._scalar("metrics/matched", float(np.count_nonzero(matched)))
        if new_area:
            self._new_area_points.append(T[:3, 3].copy())
            self._log(
                "world/new_areas",
                rr.Points3D(
                    np.array(self._new_area_points), colors=NEW_AREA_COLOR, radii=rr.Radius.ui_points(8.0)
                ),
            )
            self._log(
                "events",
                rr.TextLog(
                    f"frame {frame}: new area, local map {local_map} (Ncut {ncut:.3f}, lambda2 {lambda2:.3f})",
                    level="INFO",
                ),
            )

    def _image(self, img: NDArray[np.uint8]) -> Any:
        rr = self._rr
        if self.jpeg_quality is None:
            return rr.Image(img)
        # OpenCV encodes ~3x faster than the PIL path of rr.Image.compress (1.5 vs 4.6 ms at 752x480); it wants BGR.
        bgr = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(self.jpeg_quality)])
        if not ok:
            log.warning("JPEG encoding failed; logging the raw image")
            return rr.Image(img)
        return rr.EncodedImage(contents=buf.tobytes(), media_type="image/jpeg")

    def _extend_trajectory(self, position_m: Array, local_map: int) -> None:
        """Append a camera centre; a chunk is one line strip of one local map, at most a bounded length.

        Closed chunks stay visible at later times (latest-at semantics), so a frame re-logs only the open one.
        """
        new_chunk = (
            self._chunk_map is None
            or local_map != self._chunk_map
            or self._chunk_frames >= TRAJECTORY_CHUNK_FRAMES
        )
        if new_chunk and self._chunk_map is not None:
            last = self._chunk_points[-1]
            self._chunk_id += 1
            self._chunk_points = [last]  # start where the previous chunk ended, so the line is continuous
            self._chunk_frames = 0
        self._chunk_map = local_map
        self._chunk_points.append(position_m)
        self._chunk_frames += 1
        if len(self._chunk_points) >= 2:
            rr = self._rr
            color = local_map_colors(np.array([local_map]))[0]
            self._log(
                f"world/trajectory/{self._chunk_id}",
                rr.LineStrips3D([np.array(self._chunk_points)], colors=color, radii=rr.Radius.ui_points(2.0)),
            )

    def log_landmarks(
        self,
        frame: int,
        points_world: Array,
        local_map: NDArray[np.int64],
        landmark_ids: NDArray[np.int64],
    ) -> None:
        """Log the landmarks of all local maps at a frame (replacing those logged before).

        Args:
            frame: frame index (the ``frame`` time line); the ``time`` line keeps its last value.
            points_world: (N, 3) landmark positions in the world frame, metres.
            local_map: (N,) id of the local map holding each landmark (colour, stable palette).
            landmark_ids: (N,) landmark ids (stored as the ``landmark_id`` component, shown on hover).

        Raises:
            ConfigError: if the array shapes disagree or the recorder is closed.
        """
        if self._closed:
            raise ConfigError(f"RerunRecorder({self.path}): log_landmarks after close()")
        pts = (
            np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
            if np.size(points_world)
            else np.zeros((0, 3))
        )
        maps = np.asarray(local_map, dtype=np.int64).reshape(-1)
        ids = np.asarray(landmark_ids, dtype=np.int64).reshape(-1)
        if not (pts.shape[0] == maps.shape[0] == ids.shape[0]):
            raise ConfigError(
                f"RerunRecorder.log_landmarks: expected (N, 3), (N,), (N,), got {np.shape(points_world)}, {maps.shape}, {ids.shape}"
            )
        rr = self._rr
        rec = self._rec
        if hasattr(rec, "set_time"):
            rec.set_time("frame", sequence=int(frame))
        else:
            rr.set_time_sequence("frame", int(frame), recording=rec)
        self._log(
            "world/landmarks",
            rr.Points3D(
                pts.astype(np.float32), colors=local_map_colors(maps), radii=rr.Radius.ui_points(2.5)
            ),
            rr.AnyValues(landmark_id=ids, local_map=maps),
        )

    def close(self) -> None:
        """Flush everything to the file and close it (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._rec.flush()
        self._rec.disconnect()
        log.info("wrote the Rerun recording %s", self.path)

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
