"""New-area detection: validate the spectral bisection of the covisibility graph (paper Sec. III-C).

Every ``partition_every`` frames the covisibility graph of the active local map (Eq. 3) is split in two by
normalized spectral clustering (:mod:`vision_submaps.areas.spectral`). A detector then decides whether the split
marks the robot's entry into a new area. Two detectors are registered (:func:`make_area_detector`):

``paper``
    Exactly Eq. (8): the split is accepted when ``Ncut <= ncut_max`` and ``λ2 <= lambda2_max`` (0.3 and
    0.25), with only the guards the maths needs (a minimum graph size, a minimum cluster size).

``persistent`` (also registered as ``default``)
    The spectral bisection and Eq. (8) stay at the core; a split must also be supported by evidence that a
    camera has *moved into* the new cluster's region. With perfect data association the paper's rule alone
    splits inside single rooms (a forward-moving camera sees one wall at a time, so walls separate as
    cleanly as doorways) and 0.6-0.9 m before a doorway (the next area's landmarks seen through the door
    form their own cluster). The persistent detector therefore requires, all at once:

    1. *View dominance*: of the landmarks matched in the last ``view_window`` frames, at least
       ``view_min_new`` belong to the new cluster (the one holding most of the current view) — the old
       area is out of sight.
    2. *Geometric separation*: the two clusters' landmarks are separated by a plane; two normals are tried
       (Fisher's discriminant direction, which follows elongated clusters such as a corridor beside a room,
       and the difference of the clusters' medians) and the one misclassifying fewest landmarks wins (ties:
       Fisher's); at most ``separation_max_overlap`` of the landmarks may lie on the wrong side.
    3. *Crossing*: boundaries are measured along the camera's direction of travel over the last
       ``motion_window_m`` of its path, or, once a doorway has been found in the recent travel (test 4,
       ``crossing_direction="doorway"``, the default), over ``motion_window_m`` of its path centred on the
       doorway: the path that crossed it. (A route that turns right after a door walks along the cut it has
       just crossed; measured along its last metre the camera never leaves the old area's region. On the 32
       replayed cases of docs/area_detection.md this finds 2 more transitions, with no false split and the
       same entries elsewhere; ``"motion"`` keeps the last metre always. Without free widths, or with
       ``crossing_evidence="boundary"``, no doorway is looked for and the last metre is used.) The direction
       must point into the new cluster's side of the separating plane within 60° of its normal
       (``motion_alignment_min`` 0.5, the cosine): a camera walking along
       a cut — past one wall of the room it is in, with the cut running beside the path — does not leave the
       old cluster's region, however far it walks past its end. Two clusters seen from afar are separated by many planes, whose normals can tilt by tens of
       degrees, but the boundary that matters is the one across the camera's path. The old area's far
       boundary along that direction is the ``extent_quantile`` quantile of the contiguous bulk of its
       landmarks' projections (:func:`far_boundary`: a wall containing a door bounds the room there whatever
       cluster the door wall fell into; the quantile ignores a few mis-triangulated points, and the bulk
       ends at the first gap wider than ``extent_gap_m`` (2 m) above the median, so that far landmarks seen
       through the door from inside the room — assigned to the room's cluster because they were seen
       together with it — do not push the room's boundary metres down the next corridor). The camera must now lie at least
       ``cross_margin_m`` beyond that boundary and, since the local map began, have been at least
       ``cross_margin_m`` inside it: it has left the old area's region. A static camera can never satisfy
       this. (The plane midway between the clusters, used before, sits wherever the spectral cut happens to
       fall; at a doorway that cut lies ~1 m beyond the door until enough new landmarks accumulate, which
       made every split ~1.15 m late.) With ``require_left_view_region`` the camera must also be at least
       ``cross_margin_m`` beyond every camera position (since the map began) of a frame in which most
       matches were old landmarks: walking across a room does not leave the region its walls were seen
       from, going through a door does. Old landmarks never seen during the map's track (carried over from
       a previous map) give no such evidence and block the split.
    The geometric tests (2 and 3) work on the floor plan when the caller gives the camera's image-down
    axis (``cam_down_world``, the pipeline does): its running mean estimates the vertical and every position
    loses its vertical component. Areas are separated horizontally; without this, a cut between landmarks
    high on the walls and low ones, or a tilted separating plane, could pass for an area boundary.

    4. *Doorway* (``crossing_evidence``, default ``"both"``): where the caller gives the free width of the
       way at the camera (``free_width_m``, from the dense-stereo occupancy grid of
       :mod:`vision_submaps.areas.freespace`), the camera must also have walked through a doorway in its last
       ``doorway_window_m`` (4 m) of travel, and be ``doorway_margin_m`` (0.3 m) past it: a narrow minimum
       of the free width (at most ``doorway_max_width_m``, 1.6 m), with the way wider by 25 % within
       1.5 m before it and again between it and the camera (:meth:`PersistentAreaDetector._doorway`). A
       wider minimum, up to ``doorway_wide_max_width_m`` (1.8 m), counts when the way is wider by 50 %
       (``doorway_wide_widening``) on both sides: double doors, whose 1.8 m opening reads 1.65 m in the grid
       (the free margin), join two rooms, and a corridor's narrower stretch does not widen by half. (Up to
       2.0 m, a 1.95 m gap between furniture a metre before a door passed for the door and split the room
       early; measured on 20 validation runs, ``docs/area_detection.md``.) The
       entry is then dated at the doorway. This is the free-space cue the landmarks cannot give: region
       landmarks lie on textured surfaces, never on a door frame, and the covisibility graph of a long
       corridor is a chain whose middle is as valid a cut as a doorway (the camera never sees both ends
       together) — but the corridor keeps its width. ``"boundary"`` uses the landmark tests alone (what
       the detector does while no finite width has been given, e.g. on covisibility streams), ``"doorway"``
       the doorway instead of the landmark boundary, ``"either"`` whichever holds first. Measured on the
       replay (``docs/area_detection.md``): boundary F1 0.857, doorway 0.870 (splits inside rooms where the
       way narrows between furniture), either 0.800, both 1.000. An environment whose areas meet without
       any narrowing (an open-plan hall) is then one area; set ``crossing_evidence="boundary"`` there.
    5. *Adaptive Ncut* (the paper's future work): once ``adaptive_min_history`` partitions of this map
       are known, the cut's Ncut must also be at most ``adaptive_ratio`` times the median Ncut of the recent
       partitions of the same map, so that the threshold follows how cohesive the environment's graph is
       (off by default: the cut between two walls of one room keeps the median low, which blocked true
       transitions).
    6. *Eq. (8) and persistence*: the cut satisfies the paper's thresholds (``evidence_ncut_max`` and
       ``evidence_lambda2_max``, by default the paper's 0.3 and 0.25) and 1-5 hold for ``persist_runs``
       consecutive partitions with the same cut (Jaccard overlap of the new cluster at least
       ``persist_overlap``): 12 partitions, 0.6 s at 20 Hz with ``partition_every=1`` (at other frame rates
       the run scales the counts to the same time, :meth:`AreaConfig.at_rate`), is long enough that a
       cut that only appears while the camera sweeps past one wall of a room does not survive, and short
       enough that a door crossing is decided within about half a metre of walking. ``crossing_runs``
       (default: all 12) sets how many of the last partitions the camera tests (3 and 4) must hold in; the
       graph tests must hold in all ``persist_runs``. Fewer (the cut persisting while the camera approaches
       the door) gave earlier decisions but splits in the single room: 6 → F1 0.72, 3 → 0.64 in the replay.
       Two opt-in relaxations, measured on the validation worlds (``sequences/worlds/validation``, 10 runs,
       16 transitions with the 6 shipped cases' 12; ``docs/area_detection.md``): ``crossing_dips`` tolerates
       that many camera-test failures among the last ``crossing_runs + crossing_dips`` partitions of the
       streak (the camera hovering at ``cross_margin_m`` past a tilted boundary resets a strict count), and
       ``camera_level="deepest_crossed"`` asks the camera tests of the deepest passing cut whose camera tests
       hold, falling back to the deepest (a deeper cut that wrongly keeps a strip of the new room on the old
       side otherwise blocks a correct shallower one). Each finds one more transition (23 of 29 instead of 22,
       no false split, the shipped cases unchanged); together they find no more, and which L-shaped world
       seed gains differs between them, so neither is the default. (Those figures predate
       ``crossing_direction="doorway"``; on four later validation worlds, 16 runs, ``crossing_dips=3``
       changed one decision by 3 frames, and ``deepest_crossed`` gained one transition and lost one.)

Measured with ``benchmarks/replay_areas.py`` on the rendered cases and EuRoC V1_01 micro (see
``docs/area_detection.md``): these defaults find the 10 true transitions with no false split (median entry
error 0.12 m), none in the single room and none on the static real sequence; without the doorway, 9 of 10
with 2 false splits (a long corridor cut in two, a sparsely mapped room left unnoticed until 2.7 m past its
door); without the persistence and the paper thresholds, a single
room whose walls form clean graph cuts (the camera sees one wall at a time) is split when the camera walks from
one wall group's region into the other's.

Candidates (recursion levels) and isolated nodes: level 0 is the bisection of the whole graph without its
excluded nodes; each further level bisects the current view's side again. Isolated nodes and tiny
components (label -1, see :mod:`vision_submaps.areas.spectral`) never decide a level's view side. Of one
partition's candidates, the deepest whose cut passes the graph tests (Eq. 8, view dominance, separation) is
the one the camera tests, the persistence and the split use: level 0 often cuts the old room itself in two
(one half together with the next corridor), and walking past the first half is not leaving the room; the
deepest valid cut separates the area the camera is in from everything else, so the room is closed whole.

After an accepted split the cluster holding the current view becomes the new local map and the other one is
closed. Nodes excluded from the bisection (zero degree or tiny components, label -1) go with the new map
when they were matched within the view window, else with the closed one. The graph restarts on the new
map's landmarks and, by default (``keep_counts=True``), keeps their ``n_i`` and ``a_ij``: those counts are
true co-observation statistics of landmarks that stay in the map, and keeping them means the next split is
judged on the map's whole history instead of only on the frames after the transition. Set
``keep_counts=False`` to start the new map's statistics from zero.

Revisits are recognised outside the detector (:class:`vision_submaps.areas.topology.TopologicalMap`, from the
descriptors of the current view); when the caller re-enters a closed map it calls :meth:`AreaDetector.restart`
with that map's landmarks: the graph keeps the counts of those still in it, adds the others as nodes without
observations, and the camera track and validation state start afresh.

Inputs are plain arrays (no other stage is imported); outputs are :class:`AreaDecision` records.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vision_submaps.core.errors import ConfigError, VisionSubmapsError

from .covisibility import CovisibilityGraph, SimilarityMatrix
from .spectral import Bisection, SpectralConfig, bisect, ncut_value

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]


CrossingEvidence = Literal["boundary", "doorway", "both", "either"]
CameraLevel = Literal["deepest", "deepest_crossed"]
CrossingDirection = Literal["motion", "doorway"]


@dataclass(frozen=True)
class AreaConfig:
    """Parameters of new-area detection (paper values are the defaults of Eq. (8))."""

    detector: str = "default"  # "paper" (Eq. 8 only) or "persistent"; "default" is "persistent"
    ncut_max: float = 0.3  # Eq. (8) Ncut_min: largest accepted normalized cut
    lambda2_max: float = 0.25  # Eq. (8) eigv2_min: largest accepted second generalized eigenvalue
    partition_every: int = 1  # frames between two partitions of the graph
    min_graph_nodes: int = 30  # landmarks; smaller graphs are not partitioned
    min_cluster_size: int = 10  # landmarks; both sides of an accepted split have at least this many
    keep_counts: bool = True  # after a split, keep n_i and a_ij of the landmarks carried into the new map
    max_graph_nodes: int = 5000  # landmarks; beyond this the least recently matched nodes are dropped
    max_track_frames: int = 6000  # frames of camera track kept for the crossing test
    view_window: int = 3  # frames whose matched landmarks form "the current view"
    view_min_new: float = 0.85  # least fraction of the current view in the new cluster
    separation_max_overlap: float = 0.15  # largest fraction of landmarks on the wrong side of the plane
    cross_margin_m: float = 0.4  # metres the camera must be past the plane (and was before it)
    crossing_evidence: CrossingEvidence = "both"  # "boundary", "doorway", "both" or "either" (module doc)
    doorway_max_width_m: float = 1.6  # metres; the narrowest free width of a doorway passage
    doorway_widening: float = 0.25  # the free width must grow by this fraction before and after the doorway
    doorway_wide_max_width_m: float = 1.8  # metres; a wider doorway (double doors), with the widening below
    doorway_wide_widening: float = 0.5  # the widening a doorway wider than doorway_max_width_m needs
    doorway_span_m: float = 1.5  # metres of track before the doorway searched for the wider way
    doorway_window_m: float = 4.0  # metres of recent travel searched for the doorway
    doorway_margin_m: float = 0.3  # metres the camera must have walked past the doorway
    require_left_view_region: bool = (
        True  # persistent detector: camera beyond where the old area was seen from
    )
    motion_window_m: float = (
        1.0  # metres of recent travel whose direction sets the boundaries' normal (0: separating normal)
    )
    extent_gap_m: float = 2.0  # metres; a wider gap along the normal ends the old cluster's bulk
    extent_quantile: float = (
        0.95  # quantile of the old cluster's landmarks along the normal = its far boundary
    )
    evidence_ncut_max: float = 0.3  # persistent detector: largest Ncut when the geometric evidence holds
    evidence_lambda2_max: float = 0.25  # persistent detector: largest λ2 when the geometric evidence holds
    adaptive: bool = False  # persistent detector: also require the adaptive Ncut test (see module doc)
    adaptive_ratio: float = 0.6  # Ncut must be <= this times the median Ncut of recent partitions
    adaptive_min_history: int = 30  # partitions of the map needed before the adaptive test applies
    adaptive_window: int = 300  # partitions kept for the running median
    max_depth: int = 3  # persistent detector: levels of recursive bisection of the current view's cluster
    motion_alignment_min: float = 0.5  # least cosine between the recent motion and the separating normal
    entry_gap_fraction: float = 0.5  # where between the old and new clusters' boundaries the entry is dated
    persist_runs: int = 12  # consecutive partitions that must agree before a split is accepted
    persist_overlap: float = 0.6  # Jaccard overlap of the new cluster between consecutive partitions
    crossing_runs: int = 12  # of those, the last partitions in which the camera tests must hold too
    # persist_runs and crossing_runs are counted at this frame rate (Hz); a sequence at another rate gets as
    # many as cover the same time, and at least persist_min_runs (at_rate). 0: the counts are used as given.
    persist_rate_hz: float = 20.0
    persist_min_runs: int = 6  # fewest partitions a rate-scaled persistence asks for
    # Which of the cuts passing the graph tests the camera tests are asked of: "deepest" (the deepest only) or
    # "deepest_crossed" (the deepest whose camera tests hold, else the deepest); see PersistentAreaDetector.
    camera_level: CameraLevel = "deepest"
    # Direction along which the camera tests measure the boundaries: "motion" (the last motion_window_m of
    # travel) or "doorway" (through the doorway found in the recent travel, else the last motion_window_m; a
    # doorway needs free widths and crossing_evidence other than "boundary").
    crossing_direction: CrossingDirection = "doorway"
    crossing_dips: int = (
        0  # camera-test failures tolerated among the last crossing_runs + crossing_dips partitions
    )
    spectral: SpectralConfig = field(default_factory=SpectralConfig)  # solver parameters

    def __post_init__(self) -> None:
        if self.detector not in _REGISTRY_NAMES:
            raise ConfigError(
                f"unknown area detector {self.detector!r}; expected one of {sorted(_REGISTRY_NAMES)}"
            )
        positive_ints = (
            "partition_every",
            "min_graph_nodes",
            "min_cluster_size",
            "max_graph_nodes",
            "max_track_frames",
            "view_window",
            "persist_runs",
            "crossing_runs",
            "persist_min_runs",
            "max_depth",
            "adaptive_window",
        )
        for name in positive_ints:
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"area config: {name} must be >= 1, got {getattr(self, name)}")
        if not float(self.motion_window_m) >= 0.0:
            raise ConfigError(f"area config: motion_window_m must be >= 0, got {self.motion_window_m}")
        if not (math.isfinite(float(self.persist_rate_hz)) and float(self.persist_rate_hz) >= 0.0):
            raise ConfigError(f"area config: persist_rate_hz must be >= 0, got {self.persist_rate_hz}")
        if self.crossing_evidence not in get_args(CrossingEvidence):
            raise ConfigError(
                f"area config: crossing_evidence must be one of {', '.join(get_args(CrossingEvidence))}, "
                f"got {self.crossing_evidence!r}"
            )
        if self.camera_level not in get_args(CameraLevel):
            raise ConfigError(
                f"area config: camera_level must be one of {', '.join(get_args(CameraLevel))}, "
                f"got {self.camera_level!r}"
            )
        if self.crossing_direction not in get_args(CrossingDirection):
            raise ConfigError(
                f"area config: crossing_direction must be one of {', '.join(get_args(CrossingDirection))}, "
                f"got {self.crossing_direction!r}"
            )
        if int(self.crossing_dips) < 0:
            raise ConfigError(f"area config: crossing_dips must be >= 0, got {self.crossing_dips}")
        for name in (
            "doorway_widening",
            "doorway_wide_widening",
            "doorway_margin_m",
            "doorway_wide_max_width_m",
        ):
            if not float(getattr(self, name)) >= 0.0:
                raise ConfigError(f"area config: {name} must be >= 0, got {getattr(self, name)}")
        for name in (
            "view_min_new",
            "separation_max_overlap",
            "persist_overlap",
            "extent_quantile",
            "entry_gap_fraction",
        ):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ConfigError(f"area config: {name} must be in [0, 1], got {getattr(self, name)}")
        for name in (
            "ncut_max",
            "lambda2_max",
            "cross_margin_m",
            "doorway_max_width_m",
            "doorway_span_m",
            "doorway_window_m",
            "adaptive_ratio",
            "evidence_ncut_max",
            "evidence_lambda2_max",
        ):
            if not float(getattr(self, name)) > 0.0:
                raise ConfigError(f"area config: {name} must be > 0, got {getattr(self, name)}")

    def at_rate(self, rate_hz: float) -> AreaConfig:
        """This configuration for a sequence at ``rate_hz``: the persistence counts scaled to cover the same time.

        The persistence (``persist_runs``, ``crossing_runs``) is a time: the cut of a camera sweeping past one
        wall lasts as long as the sweep, and a door crossing should be decided within about half a metre of
        walking. The counts are given for ``persist_rate_hz``; at another rate each becomes
        ``round(count * rate_hz / persist_rate_hz)``, and at least ``persist_min_runs`` (a count below that
        is kept as it is). 12 partitions at 20 Hz (0.6 s) are 6 at 10 Hz and 18 at 30 Hz; at 5 Hz they stay
        6 (1.2 s). On rendered worlds at 10 Hz, 6 and 12 gave the same results (chain, ring/loop,
        return_trip, narrow_quick: 13 of 14 transitions each); at 5 Hz, 6 found 10 of 12 against 8 of 12
        (docs/area_detection.md). Unchanged when ``persist_rate_hz`` is 0 or the rate is unknown (NaN).
        """
        base = float(self.persist_rate_hz)
        if base <= 0.0 or not (math.isfinite(rate_hz) and rate_hz > 0.0):
            return self

        def scaled(n: int) -> int:
            return n if n <= self.persist_min_runs else max(self.persist_min_runs, round(n * rate_hz / base))

        return replace(self, persist_runs=scaled(self.persist_runs), crossing_runs=scaled(self.crossing_runs))

    @staticmethod
    def from_dict(values: Mapping[str, Any]) -> AreaConfig:
        """Build a config from a mapping (e.g. a YAML section); unknown keys raise ConfigError naming them."""
        known = {f.name for f in fields(AreaConfig)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f"unknown area config key(s): {', '.join(unknown)}")
        kwargs = dict(values)
        if isinstance(kwargs.get("spectral"), Mapping):
            sknown = {f.name for f in fields(SpectralConfig)}
            sunknown = sorted(set(kwargs["spectral"]) - sknown)
            if sunknown:
                raise ConfigError(f"unknown area.spectral config key(s): {', '.join(sunknown)}")
            kwargs["spectral"] = SpectralConfig(**kwargs["spectral"])
        return AreaConfig(**kwargs)


@dataclass(frozen=True)
class AreaDecision:
    """The outcome of one frame of new-area detection.

    Attributes:
        frame: frame index.
        n_nodes: landmarks in the covisibility graph at this frame (before a split restarts it).
        ncut: Ncut of this frame's bisection (Eqs. 4-6); NaN when no partition ran or none was possible.
        lambda2: second generalized eigenvalue (Eq. 2); NaN when not computed.
        split: True when a new area was detected at this frame.
        new_map_ids: (k,) int64 landmarks that form the new local map (empty unless ``split``).
        closed_map_ids: (c,) int64 landmarks of the closed local map (empty unless ``split``).
        reason: why the split was accepted or rejected (short, machine-greppable words).
        entered_frame: for a split, the frame at which the camera entered the new area as the detector
            estimates it (the persistent detector: the first frame of the camera track past the old area's
            boundary, which the split's evidence needed to persist beyond); ``frame`` when not estimated,
            -1 when there is no split.
    """

    frame: int
    n_nodes: int
    ncut: float
    lambda2: float
    split: bool
    new_map_ids: NDArray[np.int64]
    closed_map_ids: NDArray[np.int64]
    reason: str
    entered_frame: int = -1


@dataclass(frozen=True)
class Candidate:
    """A bisection with its sides resolved into old/new clusters and their geometry (for validation).

    Attributes:
        frame: frame index.
        bisection: the spectral result over ``sim`` rows.
        sim: the similarity matrix the bisection ran on.
        new_side: 0 or 1, the side holding most of the current view.
        view_fraction_new: fraction of the current view's landmarks (with a side) on the new side.
        new_ids: (k,) int64, landmarks of the new map (new side plus recently matched excluded nodes).
        closed_ids: (c,) int64, the others.
        points_old: (a, 3) world positions of the old side's landmarks with a known position, metres.
        points_new: (b, 3) the same for the new side.
        ncut: Ncut of the split new cluster | rest on the whole graph (Eqs. 4-6).
        lambda2: second eigenvalue of the (sub)graph whose bisection produced the new cluster (Eq. 2).
        level: 0 for the bisection of the whole graph, k for the k-th recursive bisection of the view's side.
    """

    frame: int
    bisection: Bisection
    sim: SimilarityMatrix
    new_side: int
    view_fraction_new: float
    new_ids: NDArray[np.int64]
    closed_ids: NDArray[np.int64]
    points_old: Array
    points_new: Array
    ncut: float
    lambda2: float
    level: int


@dataclass(frozen=True)
class _Geometry:
    """A candidate's landmark clusters as the geometric tests see them (floor plan when the vertical is known).

    Attributes:
        P_old: (a, 3) old cluster's positions, metres.
        P_new: (b, 3) new cluster's positions, metres.
        plane: :func:`separating_plane` of the two, or None (medians coincide, or a cluster too small).
    """

    P_old: Array
    P_new: Array
    plane: tuple[Array, float, float] | None


def _empty_ids() -> NDArray[np.int64]:
    return np.zeros((0,), dtype=np.int64)


class AreaDetector(ABC):
    """Covisibility graph + spectral bisection + a validation rule (implemented by subclasses).

    Call :meth:`update` once per frame, in frame order. When the pipeline switches the active local map by
    itself (re-entering a closed map), call :meth:`restart` with the landmarks of the map now active.
    """

    name: ClassVar[str] = ""

    def __init__(self, config: AreaConfig | None = None) -> None:
        self.config = config or AreaConfig()
        self._spectral = replace(self.config.spectral, min_cluster_size=self.config.min_cluster_size)
        self.graph = CovisibilityGraph()
        self._recent: deque[NDArray[np.int64]] = deque(maxlen=self.config.view_window)
        self._track_frames: deque[int] = deque(maxlen=self.config.max_track_frames)
        self._track_pos: deque[Array] = deque(maxlen=self.config.max_track_frames)
        self._track_ids: deque[NDArray[np.int64]] = deque(maxlen=self.config.max_track_frames)
        self._track_width: deque[float] = deque(maxlen=self.config.max_track_frames)
        self._has_widths = False  # a finite free width was given once: the doorway test has evidence
        self._last_fiedler: dict[int, float] = {}
        self._frames_since_partition = 0
        self._down_sum = np.zeros(3)
        self._reset_validation()

    # ------------------------------------------------------------------------------------------ public
    def restart(self, frame: int, landmark_ids: ArrayLike, keep_counts: bool | None = None) -> None:
        """Restart on a new active local map: the graph keeps only ``landmark_ids`` and validation resets.

        Args:
            frame: frame index of the switch.
            landmark_ids: (k,) int64 landmarks of the local map now active.
            keep_counts: keep the counts of the kept landmarks; None uses ``config.keep_counts``.
        """
        keep = self.config.keep_counts if keep_counts is None else keep_counts
        self.graph.restart(np.asarray(landmark_ids, dtype=np.int64), keep_counts=keep)
        self._track_frames.clear()
        self._track_pos.clear()
        self._track_ids.clear()
        self._track_width.clear()
        self._last_fiedler.clear()
        self._reset_validation()
        logger.debug("frame %d: covisibility graph restarted on %d landmarks", frame, len(self.graph))

    def update(
        self,
        frame: int,
        matched_ids: ArrayLike,
        map_ids: ArrayLike,
        map_points_world: ArrayLike,
        cam_position_world: ArrayLike,
        removed_ids: ArrayLike | None = None,
        cam_down_world: ArrayLike | None = None,
        free_width_m: float | None = None,
    ) -> AreaDecision:
        """Add one frame and decide whether the robot entered a new area.

        Args:
            frame: frame index (increasing).
            matched_ids: (m,) int64 ids of the landmarks matched in this frame.
            map_ids: (M,) int64 ids of the active map's landmarks (a superset is fine; graph nodes missing from
                it are dropped from the graph at the next partition).
            map_points_world: (M, 3) float64 their positions in the world frame, metres.
            cam_position_world: (3,) camera centre in the world frame, metres.
            removed_ids: optional (r,) int64 landmarks removed from the map since the previous frame.
            cam_down_world: optional (3,) the camera's image-down axis (y of the OpenCV camera frame) in the
                world frame. Its running mean estimates the vertical, and the geometric tests then work in
                the horizontal plane (areas are separated on the floor plan; a cut between landmarks high on
                the walls and low ones is no boundary). Without it the tests use the full 3D positions.
            free_width_m: optional free width of the way at the camera, across its direction of travel,
                metres (:class:`vision_submaps.areas.freespace.FreeSpace`; NaN: unknown). It gives the doorway
                test its evidence; while no finite width has been given, the detector uses the landmark
                boundary test alone.

        Returns:
            The frame's :class:`AreaDecision`.
        """
        cfg = self.config
        matched = np.unique(np.asarray(matched_ids, dtype=np.int64).reshape(-1))
        ids_m = np.asarray(map_ids, dtype=np.int64).reshape(-1)
        pts_m = np.asarray(map_points_world, dtype=np.float64)
        cam = np.asarray(cam_position_world, dtype=np.float64).reshape(-1)
        if pts_m.shape != (ids_m.shape[0], 3):
            raise VisionSubmapsError(
                f"frame {frame}: map_points_world must be ({ids_m.shape[0]}, 3), got {pts_m.shape}"
            )
        if cam.shape != (3,) or not np.all(np.isfinite(cam)):
            raise VisionSubmapsError(f"frame {frame}: cam_position_world must be a finite 3-vector")
        if removed_ids is not None:
            self.graph.remove_nodes(np.asarray(removed_ids, dtype=np.int64))
        if cam_down_world is not None:
            down = np.asarray(cam_down_world, dtype=np.float64).reshape(-1)
            if down.shape == (3,) and np.all(np.isfinite(down)) and float(np.linalg.norm(down)) > 0.0:
                self._down_sum += down / np.linalg.norm(down)
        self.graph.add_frame(frame, matched)
        self._recent.append(matched)
        self._track_frames.append(int(frame))
        self._track_pos.append(cam.copy())
        self._track_ids.append(matched)
        width = math.nan if free_width_m is None else float(free_width_m)
        self._track_width.append(width)
        if math.isfinite(width):
            self._has_widths = True
        n_nodes = len(self.graph)
        self._frames_since_partition += 1
        if self._frames_since_partition < cfg.partition_every:
            return AreaDecision(
                frame, n_nodes, math.nan, math.nan, False, _empty_ids(), _empty_ids(), "skipped"
            )
        self._frames_since_partition = 0

        order = np.argsort(ids_m, kind="stable")
        ids_sorted = ids_m[order]
        self._prune(ids_sorted, frame)
        n_nodes = len(self.graph)
        if n_nodes < cfg.min_graph_nodes:
            return AreaDecision(
                frame, n_nodes, math.nan, math.nan, False, _empty_ids(), _empty_ids(), "small_graph"
            )
        sim = self.graph.similarity()
        v0 = np.array([self._last_fiedler.get(int(i), 0.0) for i in sim.ids]) if self._last_fiedler else None
        bis = bisect(sim.W, self._spectral, v0=v0, check=False)
        if np.any(bis.fiedler != 0.0):
            self._last_fiedler = dict(zip(sim.ids.tolist(), bis.fiedler.tolist(), strict=True))
        if not bis.split:
            self._on_no_candidate()
            return AreaDecision(
                frame, n_nodes, bis.ncut, bis.lambda2, False, _empty_ids(), _empty_ids(), "no_bisection"
            )
        accept, reason, cand = self._decide(self._candidates(frame, sim, bis, ids_sorted, pts_m[order]), cam)
        if not accept or cand is None:
            return AreaDecision(
                frame, n_nodes, bis.ncut, bis.lambda2, False, _empty_ids(), _empty_ids(), reason
            )
        logger.info(
            "frame %d: new area (Ncut %.3f, lambda2 %.4f, level %d, %d landmarks carried, %d closed)",
            frame,
            cand.ncut,
            cand.lambda2,
            cand.level,
            cand.new_ids.size,
            cand.closed_ids.size,
        )
        entered = self._entered_frame(frame)
        self.restart(frame, cand.new_ids)
        self._track_frames.append(int(frame))
        self._track_pos.append(cam.copy())
        self._track_ids.append(matched)
        self._track_width.append(width)
        return AreaDecision(
            frame,
            n_nodes,
            cand.ncut,
            cand.lambda2,
            True,
            cand.new_ids,
            cand.closed_ids,
            reason,
            entered_frame=entered,
        )

    # ------------------------------------------------------------------------------------- internals
    def _prune(self, ids_sorted: NDArray[np.int64], frame: int) -> None:
        """Drop graph nodes that left the map, and the least recently seen beyond ``max_graph_nodes``."""
        nodes = self.graph.node_ids()
        if ids_sorted.size:
            pos = np.clip(np.searchsorted(ids_sorted, nodes), 0, ids_sorted.size - 1)
            gone = nodes[ids_sorted[pos] != nodes]
        else:
            gone = nodes
        if gone.size:
            self.graph.remove_nodes(gone)
        excess = len(self.graph) - self.config.max_graph_nodes
        if excess > 0:
            sim = self.graph.similarity()
            oldest = sim.ids[np.argsort(sim.last_seen, kind="stable")[:excess]]
            self.graph.remove_nodes(oldest)
            logger.debug("frame %d: dropped %d least recently seen graph nodes", frame, excess)

    def _candidates(
        self,
        frame: int,
        sim: SimilarityMatrix,
        bis: Bisection,
        ids_sorted: NDArray[np.int64],
        pts_sorted: Array,
    ) -> Iterator[Candidate]:
        """Candidate splits, from the whole graph's bisection down the recursive bisections of the view's side.

        Level 0 is the bisection of the whole graph. While ``level < max_depth`` and the current view's side
        is large enough, that side is bisected again and its own view side becomes the next candidate's new
        cluster (against all the other nodes). The paper detector uses level 0 only (``max_depth`` 1).
        """
        cfg = self.config
        view = np.unique(np.concatenate(list(self._recent))) if self._recent else _empty_ids()
        in_view = np.isin(sim.ids, view)
        pos = np.clip(np.searchsorted(ids_sorted, sim.ids), 0, max(ids_sorted.size - 1, 0))
        known = ids_sorted[pos] == sim.ids if ids_sorted.size else np.zeros(sim.ids.size, dtype=bool)
        pts = np.full((sim.ids.size, 3), np.nan)
        pts[known] = pts_sorted[pos[known]]
        recent_excluded = (bis.labels < 0) & (sim.last_seen > frame - cfg.view_window)
        members = np.flatnonzero(bis.labels >= 0)  # nodes of the (sub)graph bisected at this level
        sub = bis
        labels_full = bis.labels.astype(np.int8)
        depth = self._max_depth()
        for level in range(depth):
            if level > 0:
                if members.size < 2 * cfg.min_cluster_size:
                    return
                Wsub = sim.W[members][:, members]
                sub = bisect(Wsub, self._spectral, check=False)
                if not sub.split:
                    return
            # Labels of this level's members (level 0: the whole bisection minus its excluded nodes).
            sub_labels = sub.labels[members] if level == 0 else sub.labels
            n0 = int(np.sum(in_view[members] & (sub_labels == 0)))
            n1 = int(np.sum(in_view[members] & (sub_labels == 1)))
            new_side = 1 if n1 > n0 else 0
            if level > 0:
                # New cluster: the view side of this sub-bisection; old: every other node of the graph.
                labels_full = np.where(bis.labels >= 0, 0, -1).astype(np.int8)
                labels_full[members[sub_labels == new_side]] = 1
                ncut, _, _, _ = ncut_value(sim.W, labels_full)
                new_lab = 1
            else:
                ncut = bis.ncut
                new_lab = new_side
            in_new = labels_full == new_lab
            in_old = (labels_full >= 0) & ~in_new
            v_new = int(np.sum(in_view & in_new))
            v_old = int(np.sum(in_view & in_old))
            frac = v_new / (v_new + v_old) if v_new + v_old > 0 else 0.0
            new_mask = in_new | recent_excluded
            yield Candidate(
                frame=frame,
                bisection=sub,
                sim=sim,
                new_side=new_lab,
                view_fraction_new=frac,
                new_ids=sim.ids[new_mask],
                closed_ids=sim.ids[~new_mask],
                points_old=pts[known & in_old],
                points_new=pts[known & in_new],
                ncut=float(ncut),
                lambda2=float(sub.lambda2),
                level=level,
            )
            members = members[sub_labels == new_side]

    def _max_depth(self) -> int:
        return 1

    def _entered_frame(self, frame: int) -> int:
        """Frame at which the camera entered the new area of the split accepted at ``frame``."""
        return frame

    def _horizontal(self, P: Array) -> Array:
        """Points (or vectors) with their vertical component removed; unchanged while no vertical is known."""
        norm = float(np.linalg.norm(self._down_sum))
        if norm < 1e-9:
            return P
        u = self._down_sum / norm
        return P - np.outer(P.reshape(-1, 3) @ u, u).reshape(P.shape)

    def _reset_validation(self) -> None:
        """Forget validation state (after a split or restart)."""
        return None

    def _on_no_candidate(self) -> None:
        """Called when a partition produced no admissible bisection."""
        return None

    def _eq8(self, cand: Candidate) -> bool:
        return bool(cand.ncut <= self.config.ncut_max and cand.lambda2 <= self.config.lambda2_max)

    @abstractmethod
    def _decide(self, candidates: Iterator[Candidate], cam: Array) -> tuple[bool, str, Candidate | None]:
        """Whether one of this partition's candidates is a new area: ``(accept, reason, candidate)``."""


class PaperAreaDetector(AreaDetector):
    """The paper's rule, Eq. (8): accept when ``Ncut <= ncut_max`` and ``λ2 <= lambda2_max``."""

    name = "paper"

    def _decide(self, candidates: Iterator[Candidate], cam: Array) -> tuple[bool, str, Candidate | None]:
        cand = next(candidates, None)
        if cand is not None and self._eq8(cand):
            return True, "eq8", cand
        return False, "eq8_failed", cand


class PersistentAreaDetector(AreaDetector):
    """Eq. (8) plus view dominance, geometric separation, crossing, doorway, adaptive Ncut and persistence."""

    name = "persistent"

    def _reset_validation(self) -> None:
        self._streak = 0
        self._cross_hist: deque[bool] = deque(maxlen=self.config.crossing_runs + self.config.crossing_dips)
        self._entered = -1
        self._streak_ids: NDArray[np.int64] = _empty_ids()
        self._ncut_history: deque[float] = deque(maxlen=self.config.adaptive_window)

    def _max_depth(self) -> int:
        return self.config.max_depth

    def _entered_frame(self, frame: int) -> int:
        return self._entered if 0 <= self._entered <= frame else frame

    def _on_no_candidate(self) -> None:
        self._streak = 0
        self._cross_hist.clear()

    def _decide(self, candidates: Iterator[Candidate], cam: Array) -> tuple[bool, str, Candidate | None]:
        """The deepest candidate that passes the graph tests decides; the camera tests are applied to it.

        Level 0 often cuts the old area itself in two (e.g. a room's two halves, one of them together with
        the corridor the camera walks into) while a deeper bisection of the view's side separates the new
        area from everything else. When the camera walks past the first half, level 0 would pass the camera
        tests although the camera is still in the room. The deepest candidate whose cut passes the graph
        tests (Eq. 8, view dominance, separation) is the most specific to the area the camera is in, so the
        camera tests are asked of it alone: the split waits until the camera has left the whole room, and
        the room is closed whole instead of half.
        """
        cfg = self.config
        history = np.asarray(self._ncut_history, dtype=np.float64)
        passing: list[tuple[Candidate, _Geometry]] = []
        first_reason, first = "", None
        for cand in candidates:
            if first is None:
                first = cand
            if cand.level == 0 and math.isfinite(cand.ncut):
                self._ncut_history.append(float(cand.ncut))
            geo = self._geometry(cand)
            reason = self._graph_evidence(cand, history, geo)
            if reason:
                first_reason = first_reason or f"L{cand.level}:{reason}"
                continue
            passing.append((cand, geo))
        if not passing:
            self._streak = 0
            self._cross_hist.clear()
            return False, first_reason, first
        best, best_geo = passing[-1]
        reason = self._position_evidence(best, cam, best_geo)
        if reason and cfg.camera_level == "deepest_crossed":
            for cand, geo in reversed(passing[:-1]):
                if not self._position_evidence(cand, cam, geo):
                    best, best_geo, reason = cand, geo, ""
                    break
        same = False
        if self._streak > 0:
            inter = np.intersect1d(best.new_ids, self._streak_ids, assume_unique=True).size
            union = np.union1d(best.new_ids, self._streak_ids).size
            same = union > 0 and inter / union >= cfg.persist_overlap
        self._streak = self._streak + 1 if same else 1
        self._streak_ids = np.asarray(best.new_ids)
        if not same:
            self._cross_hist.clear()
        # Partitions of this streak (the last crossing_runs + crossing_dips) in which the camera tests held.
        self._cross_hist.append(not reason)
        crossed = sum(self._cross_hist)
        if reason and self._streak >= cfg.persist_runs:
            return False, f"L{best.level}:{reason}", best
        if self._streak < cfg.persist_runs or crossed < cfg.crossing_runs:
            return False, f"L{best.level}:persisting_{self._streak}_{crossed}", best
        return True, f"L{best.level}:eq8+evidence", best

    def _geometry(self, cand: Candidate) -> _Geometry:
        """The candidate's clusters on the floor plan and the plane separating them (computed once)."""
        P_old, P_new = self._horizontal(cand.points_old), self._horizontal(cand.points_new)
        enough = min(P_old.shape[0], P_new.shape[0]) >= self.config.min_cluster_size
        return _Geometry(P_old, P_new, separating_plane(P_old, P_new) if enough else None)

    def _graph_evidence(self, cand: Candidate, history: Array, geo: _Geometry | None = None) -> str:
        """Tests on the cut itself (Eq. 8, adaptive, view, separation): empty string when all pass."""
        cfg = self.config
        if not (cand.ncut <= cfg.evidence_ncut_max and cand.lambda2 <= cfg.evidence_lambda2_max):
            return "graph_failed"
        if (
            cfg.adaptive
            and history.size >= cfg.adaptive_min_history
            and cand.ncut > cfg.adaptive_ratio * float(np.median(history))
        ):
            return "adaptive_failed"
        if cand.view_fraction_new < cfg.view_min_new:
            return "view_not_dominated"
        geo = geo or self._geometry(cand)
        if min(geo.P_old.shape[0], geo.P_new.shape[0]) < cfg.min_cluster_size:
            return "no_geometry"
        if geo.plane is None or geo.plane[2] > cfg.separation_max_overlap:
            return "not_separated"
        return ""

    def _position_evidence(self, cand: Candidate, cam: Array, geo: _Geometry | None = None) -> str:
        """Tests on where the camera is (motion, crossing, view region, doorway): empty string when all pass."""
        cfg = self.config
        geo = geo or self._geometry(cand)
        if geo.plane is None:
            return "not_separated"
        P_old, P_new = geo.P_old, geo.P_new
        n_sep = geo.plane[0]
        cam = self._horizontal(cam)
        track = self._horizontal(np.asarray(self._track_pos, dtype=np.float64))
        steps = np.linalg.norm(np.diff(track, axis=0), axis=1)
        travelled = np.concatenate([[0.0], np.cumsum(steps)])  # metres along the track up to each position
        mode: CrossingEvidence = cfg.crossing_evidence if self._has_widths else "boundary"
        door = self._doorway(travelled) if mode != "boundary" else None
        normal = n_sep
        if cfg.motion_window_m > 0.0:
            # Boundaries are measured along the camera's recent direction of travel: many planes separate two
            # clusters seen from afar (the separating normal can tilt by tens of degrees), but the boundary the
            # camera crosses is the one across its path. With crossing_direction "doorway", the path through a
            # doorway found in the recent travel is the one that crossed it (a turn right after the door no
            # longer matters).
            if door is not None and cfg.crossing_direction == "doorway":
                move = _passage(track, travelled, door, cfg.motion_window_m)
            else:
                back = np.cumsum(steps[::-1])
                k = int(np.searchsorted(back, cfg.motion_window_m))
                start = track[max(track.shape[0] - 2 - k, 0)]
                move = cam - start
            if float(np.linalg.norm(move)) < 1e-6:
                return "no_motion"
            normal = move / np.linalg.norm(move)
            if float(normal @ n_sep) <= max(0.0, cfg.motion_alignment_min):
                return "not_moving_into_new"
        if mode in ("boundary", "both") or (mode == "either" and door is None):
            reason = self._boundary_crossing(cand, cam, track, normal, P_old, P_new)
            if reason:
                return reason
        if door is not None:
            self._entered = int(self._track_frames[door])  # the doorway dates the entry
        elif mode in ("doorway", "both"):
            return "no_doorway"
        return ""

    def _boundary_crossing(
        self, cand: Candidate, cam: Array, track: Array, normal: Array, P_old: Array, P_new: Array
    ) -> str:
        """The landmark boundary test: the camera left the old cluster's region along ``normal``."""
        cfg = self.config
        # The old area's far boundary along the normal: a high quantile of its landmarks' projections (robust
        # to a few mis-triangulated points). The camera has left the old area when it is past that boundary.
        boundary = far_boundary(P_old @ normal, cfg.extent_quantile, cfg.extent_gap_m)
        s_cam = float(cam @ normal) - boundary
        if s_cam < cfg.cross_margin_m:
            return "camera_not_past_plane"
        if cfg.require_left_view_region:
            # Where the old area was seen from: camera positions of the frames in which most matches were old
            # landmarks. Walking across a room does not leave that region (its walls were seen from all over
            # it); going through a door does (the room is not seen from beyond its walls).
            viewed_old = mostly_in(self._track_ids, np.asarray(cand.closed_ids))
            if not np.any(viewed_old):
                return "old_area_not_viewed"  # e.g. landmarks carried from a previous map: no evidence
            # Camera positions are smooth and outlier-free, so the farthest one bounds the region.
            reach = float(np.max(track[viewed_old] @ normal))
            if float(cam @ normal) < reach + cfg.cross_margin_m:
                return "old_area_in_view_region"
        s_track = track @ normal - boundary
        before = np.flatnonzero(s_track <= -cfg.cross_margin_m)
        if before.size == 0:
            return "no_crossing"
        # Dating the entry: the boundary between the areas lies in the gap between the old area's far
        # boundary and the new cluster's near one (a door between a room's last landmarks and a corridor's
        # first); the camera entered the new area where its track last passed the point ``entry_gap_fraction``
        # of the way across that gap (the old boundary itself when the clusters overlap along the motion).
        near_new = float(np.quantile(P_new @ normal, 1.0 - cfg.extent_quantile)) - boundary
        gate = max(0.0, cfg.entry_gap_fraction * near_new)
        inside = np.flatnonzero(s_track < gate)
        k_in = int(inside[-1]) + 1 if inside.size else 0
        self._entered = int(self._track_frames[min(k_in, len(self._track_frames) - 1)])
        return ""

    def _doorway(self, travelled: Array) -> int | None:
        """Position in the camera track at which the camera walked through a doorway in the recent travel, or
        None; ``travelled`` is the (n,) metres along the track up to each of its positions.

        A doorway is where the free width of the way (``free_width_m`` of :meth:`update`) has a narrow
        minimum: in the last ``doorway_window_m`` of travel, the camera at least ``doorway_margin_m`` past
        it, the narrowest width is at most ``doorway_max_width_m`` and the way is wider by the factor
        ``1 + doorway_widening`` somewhere within ``doorway_span_m`` before it and somewhere between it and
        the camera; a narrowest width up to ``doorway_wide_max_width_m`` needs the factor
        ``1 + doorway_wide_widening`` instead (double doors). A corridor keeps its width (no minimum); the
        first metre of a track, where the grid holds only the first views' cone, has no wider way before it.
        """
        cfg = self.config
        w = np.asarray(self._track_width, dtype=np.float64)
        s = travelled
        if s.size < 3:
            return None
        now = s[-1]
        window = (s >= now - cfg.doorway_window_m) & (s <= now - cfg.doorway_margin_m) & np.isfinite(w)
        if not np.any(window):
            return None
        idx = np.flatnonzero(window)
        k = int(idx[np.argmin(w[idx])])
        w_k = float(w[k])
        if w_k <= cfg.doorway_max_width_m:
            wider = w_k * (1.0 + cfg.doorway_widening)
        elif w_k <= cfg.doorway_wide_max_width_m:
            wider = w_k * (1.0 + cfg.doorway_wide_widening)
        else:
            return None
        before = (s >= s[k] - cfg.doorway_span_m) & (np.arange(s.size) < k)
        after = np.arange(s.size) > k
        # Unknown widths (NaN) are no evidence; an infinite width (open space beyond the search) is wider.
        w_valid = np.where(np.isnan(w), -np.inf, w)
        if not (np.any(w_valid[before] >= wider) and np.any(w_valid[after] >= wider)):
            return None
        return k


def _passage(track: Array, travelled: Array, k: int, length_m: float) -> Array:
    """Displacement of the camera over ``length_m`` of travel centred on track position ``k`` (fewer at the
    track's ends): the direction in which it passed that point. (n, 2 or 3) track and (n,) metres travelled
    up to each position -> (2 or 3,)."""
    s = travelled
    lo = int(np.searchsorted(s, s[k] - 0.5 * length_m, side="left"))
    hi = int(np.searchsorted(s, s[k] + 0.5 * length_m, side="right")) - 1
    # At least one step on either side (steps longer than length_m / 2: low frame rates, fast motion).
    lo, hi = max(min(lo, k - 1), 0), min(max(hi, k + 1), track.shape[0] - 1)
    return np.asarray(track[hi] - track[lo], dtype=np.float64)


def mostly_in(groups: Sequence[NDArray[np.int64]], ids: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Which groups have more than half of their ids in ``ids`` (an empty group has not).

    The groups are the landmark ids matched in each frame of the camera track, which holds thousands of
    frames after a long stay in one area; one membership test over their concatenation keeps the cost linear
    in the number of ids (a few ms for 6000 frames of 50 ids, ``benchmarks/bench_partition.py timing``).

    Args:
        groups: G arrays of ids (any lengths, possibly empty).
        ids: (K,) the ids to test against.

    Returns:
        (G,) bool.
    """
    n = len(groups)
    sizes = np.fromiter(map(len, groups), dtype=np.intp, count=n)
    if not sizes.any():
        return np.zeros(n, dtype=bool)
    hits = np.isin(np.concatenate(groups), ids)
    count = np.bincount(np.repeat(np.arange(n), sizes), weights=hits, minlength=n)
    return (sizes > 0) & (count / np.maximum(sizes, 1) > 0.5)


def far_boundary(s: Array, quantile: float, gap_m: float) -> float:
    """Far boundary of a cluster along a direction: its contiguous bulk's ``quantile`` quantile.

    The projections are scanned upwards from their median; the first gap wider than ``gap_m`` ends the bulk
    (landmarks beyond such a gap are far points the covisibility cut assigned to this cluster because they
    were seen from inside it, e.g. the end of a corridor seen through a door).

    Args:
        s: (n,) projections of the cluster's landmarks, metres (n >= 1).
        quantile: quantile of the bulk taken as its boundary (robust to a few mis-triangulated points).
        gap_m: widest gap inside the bulk, metres (inf: no gap test).
    """
    ss = np.sort(s)
    if math.isfinite(gap_m) and ss.size > 1:
        mid = ss.size // 2
        wide = np.flatnonzero(np.diff(ss[mid:]) > gap_m)
        if wide.size:
            ss = ss[: mid + int(wide[0]) + 1]
    return float(np.quantile(ss, quantile))


def _best_threshold(s: Array, is_new: NDArray[np.bool_]) -> tuple[float, float]:
    """Threshold on projections ``s`` that misclassifies the fewest points; ``(offset, overlap)``."""
    order = np.argsort(s, kind="stable")
    s_sorted, new_sorted = s[order], is_new[order]
    # Threshold after the first k sorted values: errors = new ones among them + old ones after them.
    new_before = np.concatenate([[0], np.cumsum(new_sorted)])
    old_after = np.concatenate([[0], np.cumsum(~new_sorted)])
    old_after = old_after[-1] - old_after
    errors = new_before + old_after
    k = int(np.argmin(errors))
    lo = s_sorted[k - 1] if k > 0 else s_sorted[0] - 1.0
    hi = s_sorted[k] if k < s_sorted.size else s_sorted[-1] + 1.0
    return float(0.5 * (lo + hi)), float(errors[k]) / s.size


def separating_plane(P_old: Array, P_new: Array) -> tuple[Array, float, float] | None:
    """Plane separating two landmark clusters.

    Two normals are tried: Fisher's discriminant direction ``S_w^-1 (mean_new - mean_old)`` (``S_w`` the
    pooled within-cluster covariance, regularised by 1 cm²), which follows the clusters' shapes (e.g. a long
    corridor beside a room), and the difference of the clusters' medians (robust; the only one for clusters
    of fewer than 4 points). The normal whose best threshold misclassifies the fewest landmarks wins (ties:
    Fisher's).

    Args:
        P_old: (a, 3) positions of one cluster, metres.
        P_new: (b, 3) positions of the other, metres.

    Returns:
        ``(normal (3,), offset, overlap)`` with ``normal . x = offset`` the plane, ``normal`` pointing into the
        new cluster, and ``overlap`` the fraction of all landmarks on the wrong side at the threshold that
        minimises it; the plane lies midway between the last landmark projected below that threshold and
        the first above it. None when the medians coincide.
    """
    d = np.median(P_new, axis=0) - np.median(P_old, axis=0)
    if float(np.linalg.norm(d)) < 1e-6:
        return None
    normals = []
    if P_old.shape[0] >= 4 and P_new.shape[0] >= 4:
        Sw = np.cov(P_old.T) * (P_old.shape[0] - 1) + np.cov(P_new.T) * (P_new.shape[0] - 1)
        Sw = Sw / (P_old.shape[0] + P_new.shape[0] - 2) + 1e-4 * np.eye(3)
        fisher = np.linalg.solve(Sw, P_new.mean(axis=0) - P_old.mean(axis=0))
        if np.all(np.isfinite(fisher)) and float(np.linalg.norm(fisher)) > 1e-9:
            normals.append(fisher)
    normals.append(d)
    is_new = np.concatenate([np.zeros(P_old.shape[0], dtype=bool), np.ones(P_new.shape[0], dtype=bool)])
    best: tuple[float, Array, float, float] | None = None
    for v in normals:
        n = v / np.linalg.norm(v)
        offset, overlap = _best_threshold(np.concatenate([P_old @ n, P_new @ n]), is_new)
        if best is None or overlap < best[0]:
            best = (overlap, n, offset, overlap)
    assert best is not None
    return best[1], best[2], best[3]


_REGISTRY: dict[str, type[AreaDetector]] = {
    "paper": PaperAreaDetector,
    "persistent": PersistentAreaDetector,
    "default": PersistentAreaDetector,
}
_REGISTRY_NAMES = frozenset(_REGISTRY)


def detector_names() -> tuple[str, ...]:
    """Names accepted by ``AreaConfig.detector``."""
    return tuple(sorted(_REGISTRY))


def make_area_detector(config: AreaConfig | None = None) -> AreaDetector:
    """The detector named by ``config.detector`` ("paper", "persistent" or "default")."""
    cfg = config or AreaConfig()
    return _REGISTRY[cfg.detector](cfg)
