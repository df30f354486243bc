"""The pipeline: the one place where the stages are composed, frame by frame.

    frames → regions/descriptors/stereo (:mod:`stereo`) → EKF local map (:mod:`mapping`)
           → covisibility graph + area detector (:mod:`areas`) → local maps and topological map
    frames → dense-stereo range scan (:mod:`freespace`) ─┘ (free width of the way, with the map's pose)

Per frame: the front end gives the pair's stereo landmarks; the mapper predicts (visual odometry), associates
them with the active local map and updates the EKF, returning the ids of the map landmarks matched in this
frame; those ids drive the covisibility graph. Before the graph is consulted, the revisit check asks whether
the current view belongs to a closed local map (descriptor recognition with a rigid 3D check); if so, the
robot re-enters that map. Otherwise the area detector decides whether the spectral bisection marks a new
area; on a split the mapper closes its map and opens a new one whose frame is the current camera pose,
carrying over the landmarks of the new cluster.

Landmark ids are unique across local maps. A landmark carried into a new map belongs to the new map; the
closed map keeps the others. All poses written out are the rectified left camera in one world frame: the first
camera pose.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vision_submaps.areas.baselines import BASELINES
from vision_submaps.areas.config import PERSIST_RATE_HZ, AreaConfig
from vision_submaps.areas.detector import AreaDecision
from vision_submaps.areas.freespace import FreeSpace
from vision_submaps.areas.inputs import AreaInput
from vision_submaps.areas.registry import make_area_detector
from vision_submaps.areas.topology import RECOGNISED_EVENT, RevisitMatch, TopologicalMap
from vision_submaps.camera.rig import StereoRig
from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import ConfigError, VisionSubmapsError
from vision_submaps.core.geometry import se3_inverse, transform_points
from vision_submaps.core.types import StereoKeypoints, StereoLandmarks, Thumbnail
from vision_submaps.frontend.config import StereoConfig
from vision_submaps.frontend.rangescan import RangeScanner
from vision_submaps.frontend.stereo import StereoFrontend, next_pair_state
from vision_submaps.mapping import LocalMapper, LocalMapState, MapFrame, MapLandmarks, MapperConfig

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
IdArray = NDArray[np.int64]


@dataclass(frozen=True)
class RunConfig:
    """How a run is carried out; the results do not depend on these."""

    checkpoint_every: int = 100  # frames between two checkpoints of the state (for --resume); 0 disables
    prefetch_right: bool = True  # detect the next right image (and keypoints) while the map stage runs
    plots: bool = True  # write plots/ at the end (false: tables and maps only, e.g. for sweeps)

    def __post_init__(self) -> None:
        if self.checkpoint_every < 0:
            raise ConfigError(f"checkpoint_every must be >= 0, got {self.checkpoint_every}")


@dataclass(frozen=True)
class PipelineConfig:
    """All settings of a run: one section per stage (a YAML file with these sections, see docs/results.md).

    ``vision-submaps config --defaults`` prints them all as commented YAML.
    """

    frontend: StereoConfig = field(default_factory=StereoConfig)  # regions, descriptors, stereo, range scans
    mapping: MapperConfig = field(default_factory=MapperConfig)  # EKF local map and data association
    areas: AreaConfig = field(default_factory=AreaConfig)  # covisibility graph, area detector, revisits
    run: RunConfig = field(default_factory=RunConfig)  # checkpoints and parallel work

    #: Sections and keys of earlier configuration files, and where their settings are now (named in the error).
    RENAMED_KEYS: ClassVar[dict[str, str]] = {
        "stereo": "frontend",
        "freespace": "frontend.rangescan (the scans) and areas.freespace (the grid)",
        "revisit": "areas.revisit",
        "baselines": "areas.baselines",
        "method": "areas.detector",
        "checkpoint_every": "run.checkpoint_every",
        "prefetch_right": "run.prefetch_right",
        "revisit_window_frames": "areas.revisit.window_frames",
        "revisit_every_frames": "areas.revisit.every_frames",
    }


def make_detector(cfg: PipelineConfig, rate_hz: float = math.nan) -> Any:
    """The area detector of a configuration (``areas.detector``: a spectral detector or a baseline).

    Args:
        cfg: the configuration.
        rate_hz: the sequence's frame rate; the spectral detector's persistence is scaled to it
            (:meth:`AreaConfig.at_rate`; NaN: the counts as configured).
    """
    areas = cfg.areas.at_rate(rate_hz)  # the baselines keep no persistence: unchanged for them
    if areas.persist_runs != cfg.areas.persist_runs and cfg.areas.detector not in BASELINES:
        log.info(
            "area detector: the cut must persist %d partitions (%d at %.0f Hz) at this sequence's %.1f Hz",
            areas.persist_runs, cfg.areas.persist_runs, PERSIST_RATE_HZ, rate_hz,
        )  # fmt: skip
    return make_area_detector(areas)


class FrontEndOutput(NamedTuple):
    """What the per-pair stages give for one frame (:meth:`Pipeline.front_end`; also what the front-end cache
    holds, :func:`vision_submaps.core.formats.write_landmarks_npz`).

    Attributes:
        landmarks: the pair's stereo landmarks.
        n_regions: number of left-image regions.
        t_frontend_ms: front-end time, milliseconds.
        scan: (M, 3) range scan in the camera frame, or None on frames without one.
        keypoints: the pair's stereo corner keypoints for the odometry, or None (the previous pair gave enough
            landmarks, :mod:`vision_submaps.frontend.keypoints`).
        thumbnail: the small copy of the left image the odometry aligns on fast turns, or None.
    """

    landmarks: StereoLandmarks
    n_regions: int
    t_frontend_ms: float
    scan: Array | None
    keypoints: StereoKeypoints | None = None
    thumbnail: Thumbnail | None = None


@dataclass(frozen=True)
class FrameRecord:
    """What the pipeline reports for one frame (one row of ``frames.csv`` plus the pose).

    Attributes:
        frame: frame index.
        timestamp_s: seconds.
        T_world_cam: (4, 4) rectified left camera in the world (the first camera).
        row: the ``frames.csv`` values keyed by column name.
        decision: the area detector's decision (None when the frame re-entered a map instead).
        landmarks: the frame's stereo landmarks (front-end output).
        matched_mask: (N,) bool, which of ``landmarks`` were associated with the local map.
    """

    frame: int
    timestamp_s: float
    T_world_cam: Array
    row: dict[str, Any]
    decision: AreaDecision | None
    landmarks: StereoLandmarks
    matched_mask: NDArray[np.bool_]


class Pipeline:
    """Stateful per-frame processing of a rectified stereo sequence.

    Args:
        rig: the rig of the rectified frames (``Sequence.rectified_rig``).
        cfg: the configuration.
        rate_hz: the sequence's frame rate (``Sequence.rate_hz``), to which the area detector's persistence
            is scaled (:meth:`vision_submaps.areas.detector.AreaConfig.at_rate`); NaN: the configured counts.
    """

    def __init__(self, rig: StereoRig, cfg: PipelineConfig | None = None, rate_hz: float = math.nan) -> None:
        self.cfg = cfg or PipelineConfig()
        self.rig = rig
        StereoCamera.from_rig(rig)  # checks the rig now; the front end itself starts with the first pair
        # Built on the first pair that needs it (runs on cached front-end output never start its worker).
        self.frontend: StereoFrontend | None = None
        self.pairs_expected: int | None = None  # pairs the front end will compute, when known (expect_pairs)
        self._sparse_scene = False  # StereoFrontend.sparse_scene, kept across checkpoints
        self._keypoints_next = False  # StereoFrontend.keypoints_next, kept across checkpoints
        self.mapper = LocalMapper(StereoCamera.from_rig(rig), self.cfg.mapping)
        self.detector = make_detector(self.cfg, rate_hz)
        self.topology = TopologicalMap(self.cfg.areas.revisit)
        self.freespace = FreeSpace(self.cfg.areas.freespace)
        # Range scans for the free space, their height band kept off the floor.
        self.scanner = RangeScanner(rig, self.cfg.frontend.rangescan)
        self.closed: dict[int, LocalMapState] = {}
        self.frames_done = 0
        # Where the active map came from, for the revisit checks of its first frames: (first frame, parent map).
        self._young: tuple[int, int] | None = None

    # -- checkpoints: the front end holds a thread, a worker process and torch modules and is rebuilt on the next
    # pair; everything else pickles
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["frontend"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)  # the front end is rebuilt on the next pair
        self.__dict__.setdefault("pairs_expected", None)  # a checkpoint written before expect_pairs
        if "scanner" not in state:  # a checkpoint written before the scanner kept state
            self.scanner = RangeScanner(self.rig, self.cfg.frontend.rangescan)

    def expect_pairs(self, n: int | None) -> None:
        """Tell the pipeline how many pairs its front end will compute (the frames not in a front-end cache):
        a run of a few pairs does not start the front end's worker process
        (:data:`~vision_submaps.frontend.stereo.WORKER_MIN_PAIRS`)."""
        self.pairs_expected = n

    def close(self) -> None:
        """Release the front end's worker thread and process."""
        if self.frontend is not None:
            self.frontend.close()
            self.frontend = None

    # -- per frame
    def process(
        self, frame_index: int, timestamp_s: float, left: NDArray[np.uint8], right: NDArray[np.uint8]
    ) -> FrameRecord:
        """Run every stage on one rectified pair."""
        return self.process_landmarks(frame_index, timestamp_s, *self.front_end(left, right, frame_index))

    def front_end(
        self, left: NDArray[np.uint8], right: NDArray[np.uint8], frame_index: int
    ) -> FrontEndOutput:
        """The per-pair stages alone: stereo landmarks, number of left regions, milliseconds, range scan.

        The range scan (:meth:`vision_submaps.areas.freespace.RangeScanner.scan`, (M, 3) camera frame) is made on
        every ``freespace.every_frames``-th frame; it is None on the others and when ``freespace.enabled`` is off.
        """
        if self.frontend is None:
            self.frontend = StereoFrontend(self.rig, self.cfg.frontend, expected_pairs=self.pairs_expected)
            self.frontend.sparse_scene = self._sparse_scene  # a rebuilt front end (resume) keeps its mode
            self.frontend.keypoints_next = getattr(self, "_keypoints_next", False)
        t0 = time.perf_counter()
        fe = self.frontend.process(left, right)
        self._sparse_scene = self.frontend.sparse_scene
        self._keypoints_next = self.frontend.keypoints_next
        fs = self.cfg.frontend.rangescan
        scan = self.scanner.scan(left, right) if fs.enabled and frame_index % fs.every_frames == 0 else None
        return FrontEndOutput(
            fe.landmarks,
            len(fe.regions_left),
            1e3 * (time.perf_counter() - t0),
            scan,
            fe.keypoints,
            fe.thumbnail,
        )

    def follow_cached(self, fe: FrontEndOutput) -> None:
        """Take note of a pair whose front-end output came from a cache instead of :meth:`front_end`: the
        state the next pair is processed in (:func:`~vision_submaps.frontend.stereo.next_pair_state`) is
        advanced as if the front end had processed it, so that a run on a partly filled cache gives the
        output of a run without one."""
        self._sparse_scene, self._keypoints_next = next_pair_state(
            self.cfg.frontend, self._sparse_scene, fe.n_regions, len(fe.landmarks)
        )
        if self.frontend is not None:
            self.frontend.sparse_scene = self._sparse_scene
            self.frontend.keypoints_next = self._keypoints_next

    def prefetch(self, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> bool:
        """Hand the next pair to the front end ahead of :meth:`front_end` (:meth:`StereoFrontend.prefetch`);
        False when nothing was sent (no front end or worker process yet)."""
        return self.frontend.prefetch(left, right) if self.frontend is not None else False

    def process_landmarks(
        self,
        frame_index: int,
        timestamp_s: float,
        landmarks: StereoLandmarks,
        n_regions: int,
        t_frontend_ms: float,
        scan: Array | None = None,
        keypoints: StereoKeypoints | None = None,
        thumbnail: Thumbnail | None = None,
    ) -> FrameRecord:
        """Every stage after the front end, on the frame's stereo landmarks and range scan.

        The front end depends only on the images and the ``stereo`` and ``freespace`` configurations, so its
        output can be computed once and reused by runs that differ in later stages (``compare``).
        """
        t1 = time.perf_counter()
        mf = self.mapper.process(frame_index, timestamp_s, landmarks, keypoints, thumbnail)
        t2 = time.perf_counter()
        lm = self.mapper.landmarks()
        pts_world = (
            transform_points(self.mapper.T_world_map, lm.position_map_m) if len(lm.ids) else np.zeros((0, 3))
        )
        self.topology.observe(frame_index, mf.new_ids, mf.T_world_cam[:3, 3])
        # Every frame: the width at the current pose also changes on the frames without a scan.
        width = (
            self.freespace.update(scan, mf.T_world_cam, mf.T_world_cam[:3, 1])
            if self.cfg.frontend.rangescan.enabled
            else None
        )
        decision = self.detector.update(
            AreaInput(
                frame_index,
                mf.matched_ids,
                lm.ids,
                pts_world,
                mf.T_world_cam[:3, 3],
                mf.removed_ids,
                cam_down_world=mf.T_world_cam[:3, 1],
                free_width_m=width,
                free_width_lower_m=self.freespace.lower_m if width is not None else None,
            )
        )
        event = self._change_map(frame_index, decision, lm, pts_world, mf)
        t3 = time.perf_counter()
        T_world_cam = self.mapper.T_world_map @ self.mapper.T_map_cam if event else mf.T_world_cam
        self.frames_done = frame_index + 1
        row = self._row(frame_index, timestamp_s, n_regions, len(landmarks), mf, width, decision, event)
        row.update(_times(t_frontend_ms, t1, t2, t3))
        matched_mask = np.zeros(len(landmarks), dtype=bool)
        matched_mask[mf.matched_obs_index] = True
        return FrameRecord(frame_index, timestamp_s, T_world_cam, row, decision, landmarks, matched_mask)

    def _change_map(
        self, frame_index: int, decision: AreaDecision, lm: MapLandmarks, pts_world: Array, mf: MapFrame
    ) -> str:
        """Act on the detector's decision: the event that changed the active map (``""`` when none did)."""
        if decision.split:
            return self._transition(
                frame_index, decision, lm.ids, lm.descriptor, pts_world, mf.matched_ids, mf.T_world_cam
            )
        if self._young is not None:
            return self._late_revisit(frame_index, lm.ids, lm.descriptor, pts_world, mf.T_world_cam)
        return ""

    def _row(
        self,
        frame_index: int,
        timestamp_s: float,
        n_regions: int,
        n_stereo: int,
        mf: MapFrame,
        width: float | None,
        decision: AreaDecision,
        event: str,
    ) -> dict[str, Any]:
        """The ``frames.csv`` values of a frame but its times (:func:`_times`), after any change of map."""
        return {
            "frame": frame_index,
            "timestamp_s": f"{timestamp_s:.9f}",
            "n_regions": n_regions,
            "n_stereo": n_stereo,
            "n_landmarks": self.mapper.n_landmarks,
            "n_matched": mf.n_matched,
            "n_new": len(mf.new_ids),
            "n_removed": len(mf.removed_ids),
            "vo_ok": mf.vo_ok,
            "predicted_only": mf.predicted_only,
            "recovered": mf.recovered,
            "vo_keypoints": mf.vo_keypoints,
            "vo_compass": mf.vo_compass,
            "free_width_m": math.nan if width is None else width,
            "n_graph_nodes": decision.n_nodes,
            "ncut": decision.ncut,
            "lambda2": decision.lambda2,
            "new_area": bool(event),
            "event": event or decision.reason,
            "local_map": self.mapper.map_id,
        }

    def _transition(
        self,
        frame_index: int,
        decision: AreaDecision,
        ids: IdArray,
        descriptors: NDArray[np.float32],
        pts_world: Array,
        matched_ids: IdArray,
        T_world_cam: Array,
    ) -> str:
        """Close the active map; enter a revisited closed map if the view is recognised, else a new one."""
        carry = np.intersect1d(decision.new_map_ids, ids)
        leaving = ~np.isin(ids, carry)
        # What the camera sees of the area it enters: the new cluster plus this frame's matches. Recognising a
        # closed map from this frame's matches alone fails with the few (10-30) landmarks a frame matches.
        now = np.isin(ids, carry) | np.isin(ids, matched_ids)
        old_id = self.mapper.map_id
        ev = self.topology.transition(
            frame_index,
            ids[leaving],
            descriptors[leaving],
            pts_world[leaving],
            carry,
            descriptors[now],
            pts_world[now],
            T_world_cam,
            entered_frame=decision.entered_frame,
        )
        if ev.kind == "revisit" and ev.revisit is not None and ev.active_map_id in self.closed:
            self._enter_closed(ev.active_map_id, ev.revisit.T_stored_now, old_id, _door_cov(ev.revisit))
            kind = "reenter"
        else:
            self.closed[old_id] = self.mapper.start_new_map(carry)
            kind = "split"
        self._young = (frame_index, old_id) if kind == "split" else None
        if self.mapper.map_id != self.topology.active.id:
            raise VisionSubmapsError(
                f"frame {frame_index}: local map ids disagree (mapper {self.mapper.map_id}, topology {self.topology.active.id})"
            )
        self.detector.restart(frame_index, self.mapper.landmark_ids())
        log.info(
            "frame %d: %s, local map %d -> %d (%d landmarks carried)",
            frame_index,
            kind,
            old_id,
            self.mapper.map_id,
            len(carry),
        )
        return kind

    def _late_revisit(
        self,
        frame_index: int,
        ids: IdArray,
        descriptors: NDArray[np.float32],
        pts_world: Array,
        T_world_cam: Array,
    ) -> str:
        """Re-enter a closed map recognised in the first frames of a map created by a split.

        At a split the recognition sees only what is visible from the doorway; when an area is re-entered
        through another door, those are other surfaces than the ones its map holds, and the old walls come
        into view a few metres later. So a new map keeps comparing its landmarks with the closed maps (not the
        one it was split from, which the camera has just left) for ``areas.revisit.window_frames`` frames; if one is
        recognised, the robot continues in it. The active map changes (``new_area`` 1 in ``frames.csv``) but
        the area does not — the split that created the young map was the area change — so the event is
        ``"recognised"``, not ``"reenter"``, and the evaluation does not count it as a transition.

        Returns:
            ``"recognised"`` when the active map changed, else ``""``.
        """
        assert self._young is not None
        first, parent = self._young
        age = frame_index - first
        if age > self.cfg.areas.revisit.window_frames:
            self._young = None
            return ""
        if age == 0 or age % self.cfg.areas.revisit.every_frames or len(ids) == 0:
            return ""
        if self.topology.find_revisit(descriptors, pts_world, exclude=(parent,)) is None:
            return ""
        old_id = self.mapper.map_id
        ev = self.topology.transition(
            frame_index,
            ids,
            descriptors,
            pts_world,
            np.zeros(0, dtype=np.int64),
            descriptors,
            pts_world,
            T_world_cam,
            exclude=(parent,),
            recognition=True,
        )
        if ev.kind != "revisit" or ev.revisit is None or ev.active_map_id not in self.closed:
            raise VisionSubmapsError(
                f"frame {frame_index}: revisit recognised but not confirmed by the topological map"
            )
        self._enter_closed(ev.active_map_id, ev.revisit.T_stored_now, old_id)
        self.detector.restart(frame_index, self.mapper.landmark_ids())
        self._young = None
        log.info(
            "frame %d: recognised closed local map %d from new map %d; re-entered",
            frame_index,
            self.mapper.map_id,
            old_id,
        )
        return RECOGNISED_EVENT

    def _enter_closed(
        self, map_id: int, T_stored_now: Array, old_id: int, rel_cov: Array | None = None
    ) -> None:
        """Close the active map ``old_id`` and continue in the closed map ``map_id`` recognised at
        ``T_stored_now`` (the camera in the stored map's frame; ``rel_cov`` its covariance, zero when None)."""
        state = self.closed.pop(map_id)
        # The active map's frame in the stored map's frame, through the drift-corrected world.
        T_stored_current = se3_inverse(state.T_world_map) @ T_stored_now @ self.mapper.T_world_map
        self.closed[old_id] = self.mapper.switch_to_map(state, T_stored_current, rel_cov)

    # -- results
    def landmarks_world(self) -> tuple[Array, IdArray, IdArray]:
        """Every landmark of every local map in the world frame: positions (N, 3), ids (N,), local map (N,).

        A landmark that several maps hold (carried over at a split) is reported with the map it was last in.
        """
        active = self.mapper.landmarks()
        sources: list[tuple[int, Array, IdArray, Array]] = [
            (self.mapper.map_id, self.mapper.T_world_map, active.ids, active.position_map_m)
        ]
        for map_id, state in self.closed.items():
            sources.append((map_id, state.T_world_map, state.ids, state.landmarks_m))
        pts, ids, maps = [], [], []
        seen: set[int] = set()
        for map_id, T, lid, P in sources:
            keep = np.array([int(i) not in seen for i in lid], dtype=bool)
            seen.update(int(i) for i in lid)
            if np.any(keep):
                pts.append(transform_points(T, P[keep]))
                ids.append(lid[keep])
                maps.append(np.full(int(keep.sum()), map_id, dtype=np.int64))
        if not pts:
            return np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.vstack(pts), np.concatenate(ids), np.concatenate(maps)

    def local_maps_json(self) -> dict[str, Any]:
        """``local_maps.json``: local maps (id, first/last frame, landmark ids, T_world_map) and the edges."""
        data = self.topology.to_dict()
        _, ids, maps = self.landmarks_world()
        for entry in data["local_maps"]:
            mine = np.sort(ids[maps == entry["id"]])
            entry["landmark_ids"] = mine.tolist()
            entry["n_landmarks"] = int(mine.size)
            if entry["id"] == self.mapper.map_id:
                entry["T_world_map"] = self.mapper.T_world_map.tolist()
        return data


def _times(t_frontend_ms: float, t1: float, t2: float, t3: float) -> dict[str, float]:
    """The time columns of ``frames.csv`` from the front end's milliseconds and the clock before the map
    stage (``t1``), after it (``t2``) and after the area stage (``t3``), seconds."""
    return {
        "t_frontend_ms": t_frontend_ms,
        "t_map_ms": 1e3 * (t2 - t1),
        "t_areas_ms": 1e3 * (t3 - t2),
        "t_total_ms": t_frontend_ms + 1e3 * (t3 - t1),
    }


#: Rotation uncertainty of a re-entry through a door (no landmark fit), radians: a few degrees of heading.
DOOR_REENTRY_ROT_SIGMA_RAD = 0.05


def _door_cov(match: RevisitMatch) -> Array | None:
    """The relative-pose covariance of a re-entry: None (zero) for a landmark recognition, whose fit corrects
    the drift; for a re-entry through a door, the drift it did not correct — the distance between the two
    crossings (at least 0.1 m) per axis and :data:`DOOR_REENTRY_ROT_SIGMA_RAD` — so that the old landmarks are
    associated within wider gates and pull the pose back."""
    if match.door_frame < 0:
        return None
    sigma_p = max(float(match.rmse_m), 0.1)
    return np.diag([DOOR_REENTRY_ROT_SIGMA_RAD**2] * 3 + [sigma_p**2] * 3)
