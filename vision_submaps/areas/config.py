"""Parameters of new-area detection (:class:`AreaConfig`), read from the ``areas`` section of a run's YAML.

One frozen dataclass, every field with its unit and meaning; the paper's Eq. (8) thresholds are the defaults.
The tests each field switches on or off are described in :mod:`vision_submaps.areas.detector` and
:mod:`vision_submaps.areas.persistent`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar, Literal, get_args

from vision_submaps.core.errors import ConfigError

from .spectral import SpectralConfig

CrossingEvidence = Literal["boundary", "doorway", "both", "either"]
WidthMeasure = Literal["chord", "gap"]

#: The frame rate ``AreaConfig.persist_runs`` is counted at (Hz); :meth:`AreaConfig.at_rate` scales it to others.
PERSIST_RATE_HZ = 20.0
#: The fewest partitions a rate-scaled persistence asks for: at 5 Hz, six partitions (1.2 s) still tell a cut
#: that lasts from one that appears while the camera sweeps past a wall (docs/experiments/areas-docstrings.md).
PERSIST_MIN_RUNS = 6

#: The names of the registered detectors (:func:`vision_submaps.areas.registry.make_area_detector`).
#: ``default`` and ``paper`` are spectral detectors; ``fixed_size`` and ``frame_spectral`` are the baselines of
#: :mod:`vision_submaps.areas.baselines`.
DETECTOR_NAMES = frozenset({"default", "paper", "fixed_size", "frame_spectral"})


@dataclass(frozen=True)
class FreeSpaceConfig:
    """The free-space grid of the floor plan (:mod:`vision_submaps.areas.freespace`), from the range scans."""

    cell_m: float = 0.05  # grid cell size, metres
    free_margin: float = 0.1  # fraction of a ray's range before its hit not marked free (depth error)
    hit_logodds: float = 0.85  # log-odds added to a ray's end cell
    miss_logodds: float = 0.4  # log-odds removed from the cells a ray crosses
    clamp_logodds: float = 4.0  # log-odds are kept in [-clamp, clamp]
    free_logodds: float = -0.3  # a cell is free below this log-odds
    max_ray_m: float = 8.0  # scan rays longer than this on the floor plan are left out, metres
    max_width_m: float = 8.0  # free widths are searched up to this many metres (wider: inf)
    heading_window_m: float = 0.5  # metres of recent travel whose direction the width is measured across
    # Three states: a free run bounds the way only where it ends next to observed occupied cells (a wall or a
    # jamb within bound_radius_m); a run that ends in unobserved cells leaves that side open (width inf), and
    # where free space is measured but unknown the doorway test has no evidence (no split). Off: any cell not
    # seen free ends the run, and the detector uses the landmark tests alone until a finite width is seen.
    three_state: bool = True
    occupied_logodds: float = 0.3  # a cell is occupied above this log-odds (three_state)
    bound_radius_m: float = 0.15  # an occupied cell this close to a free run's end bounds it, metres
    # The width reported at the camera: "chord" (the free run across the direction of travel, free_width) or
    # "gap" (the narrowest gap between observed obstacles through the camera, gap_width: a critical line of the
    # Voronoi diagram of the grid's obstacles).
    width: WidthMeasure = "chord"

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {
            "free_margin",
            "hit_logodds",
            "miss_logodds",
            "clamp_logodds",
            "free_logodds",
            "max_ray_m",
            "max_width_m",
            "three_state",
            "occupied_logodds",
            "bound_radius_m",
            "width",
        }
    )

    def __post_init__(self) -> None:
        for name in ("cell_m", "max_ray_m", "max_width_m", "hit_logodds", "miss_logodds"):
            if not float(getattr(self, name)) > 0.0:
                raise ConfigError(f"freespace config: {name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= float(self.free_margin) < 1.0:
            raise ConfigError(f"freespace config: free_margin must be in [0, 1), got {self.free_margin}")
        if self.width not in get_args(WidthMeasure):
            raise ConfigError(
                f"freespace config: width must be one of {', '.join(get_args(WidthMeasure))}, got {self.width!r}"
            )


@dataclass(frozen=True)
class TopologyConfig:
    """Recognising and re-entering closed local maps (:mod:`vision_submaps.areas.topology`)."""

    ratio: float = 0.8  # Lowe's ratio test threshold on descriptor distances
    min_matches: int = 12  # least descriptor matches with a closed map
    min_inliers: int = 8  # least RANSAC inliers of the rigid fit
    min_inlier_ratio: float = 0.3  # least fraction of matches that are inliers
    inlier_threshold_m: float = 0.25  # metres, 3D residual of an inlier after the rigid fit
    ransac_iterations: int = 200  # RANSAC samples
    seed: int = 0  # RANSAC sampling seed
    # A recognition may move the camera by at most max_shift_m + max_shift_per_m x (metres travelled since the
    # map was last active): more than odometry can have drifted means another place that looks the same
    # (a repeated poster or wall texture). Needs the camera positions (observe); 0 disables the test.
    max_shift_m: float = 1.0
    max_shift_per_m: float = 0.1
    window_frames: int = 200  # a new local map keeps looking for a closed map it may be, this many frames
    every_frames: int = 10  # frames between two of those checks

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"min_inlier_ratio", "ransac_iterations", "seed", "max_shift_per_m", "every_frames"}
    )

    def __post_init__(self) -> None:
        if not 0.0 < self.ratio <= 1.0:
            raise ConfigError(f"topology ratio must be in (0, 1], got {self.ratio}")
        if self.min_matches < 3 or self.min_inliers < 3 or self.ransac_iterations < 1:
            raise ConfigError("topology min_matches and min_inliers must be >= 3, ransac_iterations >= 1")
        if not self.inlier_threshold_m > 0.0 or not 0.0 <= self.min_inlier_ratio <= 1.0:
            raise ConfigError("topology inlier_threshold_m must be > 0 and min_inlier_ratio in [0, 1]")
        if not (self.max_shift_m >= 0.0 and self.max_shift_per_m >= 0.0):
            raise ConfigError("topology max_shift_m and max_shift_per_m must be >= 0")
        if self.window_frames < 0 or self.every_frames < 1:
            raise ConfigError("revisit window_frames must be >= 0 and every_frames >= 1")


@dataclass(frozen=True)
class BaselineConfig:
    """Parameters of the baselines (their Ncut/λ2 thresholds are the area config's)."""

    fixed_size_landmarks: int = 150  # fixed_size: landmarks gained by a local map before a new one starts
    frame_every: int = 2  # frame_spectral: one graph node every this many frames
    frame_max_nodes: int = 400  # frame_spectral: oldest frame nodes are dropped beyond this
    frame_min_cluster: int = 10  # frame_spectral: least number of frame nodes on each side of a split
    view_window: int = 3  # frames whose matched landmarks form "the current view" (carried over)

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"frame_max_nodes", "frame_min_cluster", "view_window"}
    )


@dataclass(frozen=True)
class DoorwayConfig:
    """The doorway test on the free widths along the camera track
    (:meth:`vision_submaps.areas.persistent.PersistentAreaDetector._doorway`)."""

    max_width_m: float = 1.6  # metres; the narrowest free width of a doorway passage
    widening: float = 0.25  # the free width must grow by this fraction before and after the doorway
    wide_max_width_m: float = 1.8  # metres; a wider doorway (double doors), with the widening below
    wide_widening: float = 0.5  # the widening a doorway wider than max_width_m needs
    span_m: float = 1.5  # metres of track before the doorway searched for the wider way
    window_m: float = 4.0  # metres of recent travel searched for the doorway
    margin_m: float = 0.3  # metres the camera must have walked past the doorway

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset({"wide_max_width_m", "wide_widening", "span_m"})

    def __post_init__(self) -> None:
        for name in ("widening", "wide_widening", "margin_m", "wide_max_width_m"):
            if not float(getattr(self, name)) >= 0.0:
                raise ConfigError(f"doorway config: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("max_width_m", "span_m", "window_m"):
            if not float(getattr(self, name)) > 0.0:
                raise ConfigError(f"doorway config: {name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class BoundaryConfig:
    """The landmark boundary test: where the old cluster ends along the motion and where the entry is dated
    (:meth:`vision_submaps.areas.persistent.PersistentAreaDetector._boundary_crossing`). The default detector
    uses it only where no free widths are measured (``crossing_evidence`` "doorway" falls back to it)."""

    extent_gap_m: float = 2.0  # metres; a wider gap along the normal ends the old cluster's bulk
    extent_quantile: float = (
        0.95  # quantile of the old cluster's landmarks along the normal = its far boundary
    )
    require_left_view_region: bool = True  # the camera beyond where the old area was seen from
    entry_gap_fraction: float = 0.5  # where between the old and new clusters' boundaries the entry is dated

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"extent_gap_m", "extent_quantile", "require_left_view_region", "entry_gap_fraction"}
    )

    def __post_init__(self) -> None:
        for name in ("extent_quantile", "entry_gap_fraction"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ConfigError(f"boundary config: {name} must be in [0, 1], got {getattr(self, name)}")
        if not float(self.extent_gap_m) > 0.0:
            raise ConfigError(f"boundary config: extent_gap_m must be > 0, got {self.extent_gap_m}")


#: Landmarks the covisibility graph holds at most; beyond, the least recently matched nodes are dropped. A bound
#: on memory and on the eigen-solve, never reached by an area's map (at most ``mapping.max_landmarks`` = 200 per
#: map plus the carried ones; the largest graph of a 10,000-frame stream held 275 nodes, docs/area_detection.md).
MAX_GRAPH_NODES = 5000
#: Frames of camera track kept for the position tests (5 minutes at 20 Hz in one area; the track restarts at
#: every split). A bound on memory and on the view-region test's cost (2.8 ms at this length).
MAX_TRACK_FRAMES = 6000


@dataclass(frozen=True)
class AreaConfig:
    """Parameters of new-area detection (paper values are the defaults of Eq. (8))."""

    #: Settings that existed once and were removed: reading one is an error that says why.
    REMOVED_KEYS: ClassVar[dict[str, str]] = {
        "evidence_ncut_max": "the default detector uses ncut_max",
        "evidence_lambda2_max": "the default detector uses lambda2_max",
        "adaptive": "the adaptive Ncut test was never the default",
        "adaptive_ratio": "the adaptive Ncut test was never the default",
        "adaptive_min_history": "the adaptive Ncut test was never the default",
        "adaptive_window": "the adaptive Ncut test was never the default",
        "crossing_runs": "the camera tests must hold in all persist_runs partitions",
        "crossing_dips": "the camera tests must hold in all persist_runs partitions",
        "camera_level": "the camera tests are asked of the deepest cut that passes the graph tests",
        "crossing_direction": "boundaries are measured through the doorway when one is found, else along the motion",
        "persist_rate_hz": "persist_runs is counted at 20 Hz (PERSIST_RATE_HZ) and scaled to the sequence's rate",
        "persist_min_runs": "a rate-scaled persistence asks for at least 6 partitions (PERSIST_MIN_RUNS)",
        "view_min_new": "view dominance changed no split on either renderer (replay ablation, docs/area_detection.md)",
        "separation_max_overlap": "a threshold on the separation changed no split on either renderer (replay ablation)",
        "persist_overlap": "asking the new cluster to overlap between consecutive partitions changed no split on 21 "
        "cases of both renderers (validate_worlds, 2026-12-24)",
        "max_graph_nodes": "a memory bound never reached by an area's map: the constant MAX_GRAPH_NODES (5000)",
        "max_track_frames": "a memory bound: the constant MAX_TRACK_FRAMES (6000 frames, 5 minutes at 20 Hz)",
    }

    #: Settings that moved into a subsection: reading one at its old place is an error that names the new one.
    RENAMED_KEYS: ClassVar[dict[str, str]] = {
        **{
            f"doorway_{k}": f"areas.doorway.{k}"
            for k in (
                "max_width_m",
                "widening",
                "wide_max_width_m",
                "wide_widening",
                "span_m",
                "window_m",
                "margin_m",
            )
        },
        **{
            k: f"areas.boundary.experimental.{k}"
            for k in ("extent_gap_m", "extent_quantile", "require_left_view_region", "entry_gap_fraction")
        },
    }

    detector: str = (
        "default"  # "default" (Eq. 8 + evidence), "paper" (Eq. 8 only), "fixed_size", "frame_spectral"
    )
    ncut_max: float = 0.3  # Eq. (8) Ncut_min: largest accepted normalized cut
    lambda2_max: float = 0.25  # Eq. (8) eigv2_min: largest accepted second generalized eigenvalue
    partition_every: int = 1  # frames between two partitions of the graph
    min_graph_nodes: int = 30  # landmarks; smaller graphs are not partitioned
    min_cluster_size: int = 10  # landmarks; both sides of an accepted split have at least this many
    keep_counts: bool = True  # after a split, keep n_i and a_ij of the landmarks carried into the new map
    view_window: int = 3  # frames whose matched landmarks form "the current view"
    cross_margin_m: float = 0.4  # metres the camera must be past the plane (and was before it)
    crossing_evidence: CrossingEvidence = (
        "doorway"  # "boundary", "doorway", "both" or "either" (persistent.py)
    )
    doorway: DoorwayConfig = field(default_factory=DoorwayConfig)  # the doorway test on the free widths
    boundary: BoundaryConfig = field(default_factory=BoundaryConfig)  # the landmark boundary test (fallback)
    motion_window_m: float = (
        1.0  # metres of recent travel whose direction sets the boundaries' normal (0: separating normal)
    )
    max_depth: int = 3  # persistent detector: levels of recursive bisection of the current view's cluster
    motion_alignment_min: float = 0.5  # least cosine between the recent motion and the separating normal
    persist_runs: int = (
        12  # consecutive partitions (at 20 Hz; at_rate scales them) that must agree before a split
    )
    spectral: SpectralConfig = field(default_factory=SpectralConfig)  # solver parameters
    freespace: FreeSpaceConfig = field(
        default_factory=FreeSpaceConfig
    )  # the free-space grid (doorway evidence)
    revisit: TopologyConfig = field(default_factory=TopologyConfig)  # recognising and re-entering closed maps
    baselines: BaselineConfig = field(
        default_factory=BaselineConfig
    )  # the fixed_size / frame_spectral baselines

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {
            "keep_counts",
            "motion_window_m",
            "max_depth",
            "motion_alignment_min",
        }
    )

    def __post_init__(self) -> None:
        if self.detector not in DETECTOR_NAMES:
            raise ConfigError(
                f"unknown area detector {self.detector!r}; expected one of {sorted(DETECTOR_NAMES)}"
            )
        positive_ints = (
            "partition_every",
            "min_graph_nodes",
            "min_cluster_size",
            "view_window",
            "persist_runs",
            "max_depth",
        )
        for name in positive_ints:
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"area config: {name} must be >= 1, got {getattr(self, name)}")
        if not float(self.motion_window_m) >= 0.0:
            raise ConfigError(f"area config: motion_window_m must be >= 0, got {self.motion_window_m}")
        if self.crossing_evidence not in get_args(CrossingEvidence):
            raise ConfigError(
                f"area config: crossing_evidence must be one of {', '.join(get_args(CrossingEvidence))}, "
                f"got {self.crossing_evidence!r}"
            )
        for name in (
            "ncut_max",
            "lambda2_max",
            "cross_margin_m",
        ):
            if not float(getattr(self, name)) > 0.0:
                raise ConfigError(f"area config: {name} must be > 0, got {getattr(self, name)}")

    def at_rate(self, rate_hz: float) -> AreaConfig:
        """This configuration for a sequence at ``rate_hz``: the persistence count scaled to cover the same time.

        The persistence (``persist_runs``) is a time: the cut of a camera sweeping past one wall lasts as long
        as the sweep, and a door crossing should be decided within about half a metre of walking. The count is
        given for :data:`PERSIST_RATE_HZ` (20 Hz, EuRoC's rate); at another rate it becomes
        ``round(count * rate_hz / 20)``, and at least :data:`PERSIST_MIN_RUNS` (a count below that is kept as it
        is). 12 partitions at 20 Hz (0.6 s) are 6 at 10 Hz and 18 at 30 Hz; at 5 Hz they stay 6 (1.2 s).
        Unchanged when the rate is unknown (NaN). (Measured at 10 and 5 Hz: docs/experiments/areas-docstrings.md.)
        """
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            return self
        n = self.persist_runs
        if n > PERSIST_MIN_RUNS:
            n = max(PERSIST_MIN_RUNS, round(n * rate_hz / PERSIST_RATE_HZ))
        return replace(self, persist_runs=n)
