"""Parameters of the front end (:class:`StereoConfig`, the ``frontend`` section of a run's YAML).

One frozen dataclass read by every step of the front end (matching, refinement, triangulation noise, the
sparse-scene switch, the parallel modes), with the detection, description and dense range-scan configs nested;
it lives apart from :mod:`vision_submaps.frontend.stereo` so that the matching steps and the worker process
read it without importing the front end that drives them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from vision_submaps.core.errors import ConfigError

from .descriptors import DescriptorConfig
from .keypoints import KeypointConfig
from .photometric import ContrastConfig
from .regions import RegionConfig

REFINE_METHODS = ("ncc", "centroid")
RIGHT_REGIONS = ("detect", "search")


@dataclass(frozen=True)
class RangeScanConfig:
    """Dense-stereo range scans of the free space (:mod:`vision_submaps.frontend.rangescan`)."""

    enabled: bool = True  # compute scans and free widths (off: the area detector uses landmarks only)
    scale: int = 4  # image downsampling factor for dense stereo (4: 160x120 for 640x480)
    min_depth_m: float = 0.4  # nearest depth resolved, metres (sets the disparity search range)
    block_px: int = 5  # SGBM block size at the reduced scale, pixels (odd)
    band_below_m: float = 0.6  # scan band: metres below the camera's height
    band_above_m: float = 0.6  # scan band: metres above the camera's height
    max_range_m: float = 8.0  # scan points farther away are ignored, metres
    every_frames: int = 2  # frames between two range scans (the pipeline scans frames 0, every_frames, ...)
    surface_band_frac: float = 0.55  # the band reaches at most this fraction of the way down to the floor
    surface_window: int = 50  # scans over which the farthest floor seen is kept
    tilt_min_deg: float = 5.0  # a camera tilt found from the floor below this is taken as level, degrees
    tilt_max_deg: float = 30.0  # tilts up and down searched for the floor, degrees

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"min_depth_m", "block_px", "surface_band_frac", "surface_window", "tilt_min_deg", "tilt_max_deg"}
    )

    def __post_init__(self) -> None:
        if int(self.scale) < 1 or int(self.every_frames) < 1:
            raise ConfigError("rangescan config: scale and every_frames must be >= 1")
        if int(self.block_px) < 3 or int(self.block_px) % 2 == 0:
            raise ConfigError(f"rangescan config: block_px must be odd and >= 3, got {self.block_px}")
        for name in ("min_depth_m", "max_range_m"):
            if not float(getattr(self, name)) > 0.0:
                raise ConfigError(f"rangescan config: {name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= float(self.tilt_min_deg) <= float(self.tilt_max_deg) <= 60.0:
            raise ConfigError(
                "rangescan config: need 0 <= tilt_min_deg <= tilt_max_deg <= 60, got "
                f"{self.tilt_min_deg} and {self.tilt_max_deg}"
            )
        if not 0.0 < float(self.surface_band_frac) <= 1.0 or int(self.surface_window) < 1:
            raise ConfigError(
                "rangescan config: surface_band_frac must be in (0, 1] and surface_window >= 1, got "
                f"{self.surface_band_frac} and {self.surface_window}"
            )


@dataclass(frozen=True)
class StereoConfig:
    """Parameters of the stereo front end (detection and description configs nested)."""

    contrast: ContrastConfig = field(default_factory=ContrastConfig)  # low-contrast images stretched first
    regions: RegionConfig = field(default_factory=RegionConfig)  # region detection
    descriptors: DescriptorConfig = field(default_factory=DescriptorConfig)  # region description
    row_tol_px: float = 2.0  # max |v_left - v_right| of a candidate pair, pixels (rectification residual)
    min_disparity_px: float = 1.0  # smallest disparity accepted, pixels (farthest point)
    max_disparity_px: float = 192.0  # largest disparity accepted, pixels (nearest point)
    max_height_ratio: float = 1.3  # max ratio of the vertical extents sqrt(Σ_yy) of a candidate pair
    max_area_ratio: float = 2.0  # max ratio of the ellipse areas of a candidate pair
    max_descriptor_dist: float = 0.75  # max L2 distance between RootSIFT descriptors (unit norm; 0..sqrt 2)
    ratio: float = (
        0.85  # Lowe ratio: best distance / second-best distance (among distinct regions) below this
    )
    mutual: bool = True  # keep a match only if it is also the right region's best left candidate
    refine: str = "ncc"  # sub-pixel disparity: "ncc" (row NCC + parabola) or "centroid" (region centroids)
    ncc_window_scale: float = 1.0  # NCC Gaussian window σ in units of the ellipse axes
    ncc_search_px: float = 3.0  # NCC searches ±this around the centroid disparity, pixels
    ncc_grid: int = 15  # NCC window sampled on ncc_grid x ncc_grid cells (≥ 1 px apart) around the centre
    ncc_max_cell_px: float = 1.0  # largest spacing of the NCC grid cells, pixels (1 = plain pixel grid)
    min_ncc: float = 0.9  # matches whose best NCC is lower are rejected
    sigma_u_px: float = 0.2  # std. dev. of the left centre's u, pixels (region centroid noise)
    sigma_v_px: float = 0.2  # std. dev. of the left centre's v, pixels
    sigma_d_px: float = 0.2  # std. dev. of the disparity, pixels
    # Sparse scenes: once a pair's left image keeps fewer than sparse_below regions (0: never), the next pairs
    # are detected with sparse_regions (finer MSER steps, looser stability), until the left image keeps at least
    # sparse_exit x sparse_below regions again (StereoFrontend.sparse_scene).
    sparse_below: int = 100
    sparse_exit: float = 1.6
    sparse_regions: RegionConfig = field(
        default_factory=lambda: RegionConfig(mser_delta=3, mser_max_variation=0.5)
    )  # region detection in sparse scenes
    keypoints: KeypointConfig = field(
        default_factory=KeypointConfig
    )  # corners for the odometry, sparse scenes
    rangescan: RangeScanConfig = field(
        default_factory=RangeScanConfig
    )  # dense-stereo scans of the free space
    # The right image's regions: "detect" (detected like the left image's, matched by descriptor) or "search"
    # (each left region found along its row by NCC, coarse to fine: matching.search_along_rows).
    right_regions: str = "detect"
    search_level: int = 1  # "search": pyramid level of the coarse search (1: half size)
    search_grid: int = 7  # "search": NCC window of search_grid x search_grid cells at that level
    search_ratio: float = 0.7  # "search": largest (1 - best NCC) / (1 - NCC of the best shift away from it)
    parallel_detect: bool = True  # detect and describe the left and right images at the same time
    right_in_process: bool = True  # with parallel_detect: the right image in a child process, not a thread

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {
            "max_height_ratio",
            "max_area_ratio",
            "mutual",
            "refine",
            "ncc_window_scale",
            "ncc_search_px",
            "ncc_grid",
            "ncc_max_cell_px",
            "min_ncc",
            "parallel_detect",
            "right_in_process",
            "right_regions",
            "search_level",
            "search_grid",
            "search_ratio",
        }
    )

    def __post_init__(self) -> None:
        if self.refine not in REFINE_METHODS:
            raise ConfigError(f"StereoConfig.refine must be one of {REFINE_METHODS}, got {self.refine!r}")
        if self.right_regions not in RIGHT_REGIONS:
            raise ConfigError(
                f"StereoConfig.right_regions must be one of {RIGHT_REGIONS}, got {self.right_regions!r}"
            )
        if not (0 <= self.search_level <= 3 and self.search_grid >= 3 and 0.0 < self.search_ratio <= 1.0):
            raise ConfigError(
                "StereoConfig: need search_level in [0, 3], search_grid >= 3, search_ratio in (0, 1]"
            )
        if not (0.0 < self.min_disparity_px < self.max_disparity_px):
            raise ConfigError("StereoConfig: need 0 < min_disparity_px < max_disparity_px")
        if min(self.sigma_u_px, self.sigma_v_px, self.sigma_d_px) <= 0.0:
            raise ConfigError("StereoConfig: pixel noise std. devs. must be > 0")
        if not (0.0 < self.ratio <= 1.0) or self.row_tol_px < 0.0:
            raise ConfigError("StereoConfig: need 0 < ratio <= 1 and row_tol_px >= 0")
        if self.sparse_below < 0 or self.sparse_exit < 1.0:
            raise ConfigError("StereoConfig: need sparse_below >= 0 and sparse_exit >= 1")
