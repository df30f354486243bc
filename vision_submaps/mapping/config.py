"""Settings of the map stage: :class:`MapperConfig` (gates, landmark management, prediction noise, odometry).

Plain frozen dataclass read from the ``mapping`` section of a run configuration; its ``odometry`` field holds
the frame-to-frame odometry's :class:`vision_submaps.mapping.odometry.OdometryConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from vision_submaps.core.errors import ConfigError

from .odometry import OdometryConfig


@dataclass(frozen=True)
class MapperConfig:
    """Settings of the EKF local map stage."""

    pixel_sigma_px: float = 0.3  # std of each stereo measurement coordinate (u_left, v, u_right), pixels
    gate_probability: float = 0.99  # χ²(3) individual-compatibility gate on the stereo innovation
    joint_probability: float = 0.99  # χ²(3k) joint-compatibility bound on the associated batch
    max_descriptor_dist: float = 0.5  # largest L2 distance between unit RootSIFT descriptors to associate
    ratio_test: float = 0.9  # best / second-best descriptor distance among gated candidates (1 disables)
    image_margin_px: float = 2.0  # a landmark is predicted visible when it projects this far inside the image
    min_depth_m: float = 0.1  # landmarks closer than this to the camera are not predicted visible, metres
    # Observations whose stereo parallax (baseline / depth = disparity / focal length) is below this create no
    # landmarks, radians: 0.015 is 6 px of disparity at f = 400 px (8 m at a 0.12 m baseline), 3.4 px at
    # f = 229 px; an angle, so the same points are mapped whatever the image resolution.
    min_init_parallax_rad: float = 0.015
    max_new_per_frame: int = 40  # at most this many landmarks created per frame (best quality first)
    max_landmarks: int = 200  # cap on the landmarks of the active local map
    removal_min_visible: int = 5  # frames predicted visible before the removal rule applies
    removal_min_found_ratio: float = 0.5  # found / predicted-visible below this removes the landmark
    min_update_matches: int = 1  # fewer associations: no update (predict only)
    max_update_obs: int = 50  # at most this many associations enter the update (seeded random subset; 0: all)
    recover_below_matches: int = 6  # fewer associations (with landmarks in view): try relocalisation
    ransac_check_below: int = 20  # smaller batches (and all after constant velocity) get a P3P RANSAC check
    # The odometry covariance only sets the association gates; the prediction noise is the motion model's.
    odometry_gates_only: bool = True
    inverse_depth: bool = True  # new landmarks in anchored inverse depth (False: Cartesian map points)
    # Re-observed inverse-depth landmarks whose linearity index (Civera et al. 2008) is below this become
    # Cartesian points (0 keeps them in inverse depth).
    cartesian_linearity_index: float = 0.1
    # Cartesian landmarks: re-evaluate the initial pixel covariance at the first re-observation.
    recheck_init_cov: bool = True
    cv_rot_sigma_rad_s: float = 0.5  # constant-velocity angular-velocity noise σ_ω, rad/s
    cv_trans_sigma_m_s: float = 0.5  # constant-velocity linear-velocity noise σ_v, m/s
    blas_threads: int = 1  # BLAS threads while processing a frame (0 leaves the process setting alone)
    # Frame-to-frame odometry settings; its pixel_sigma_px is replaced by ours.
    odometry: OdometryConfig = field(default_factory=OdometryConfig)

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {
            "image_margin_px",
            "min_depth_m",
            "removal_min_visible",
            "removal_min_found_ratio",
            "min_update_matches",
            "max_update_obs",
            "recover_below_matches",
            "ransac_check_below",
            "odometry_gates_only",
            "cartesian_linearity_index",
            "recheck_init_cov",
            "blas_threads",
        }
    )

    def __post_init__(self) -> None:
        for name in ("gate_probability", "joint_probability"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ConfigError(f"MapperConfig.{name}={getattr(self, name)} must be in (0, 1)")
        if self.pixel_sigma_px <= 0:
            raise ConfigError(f"MapperConfig.pixel_sigma_px={self.pixel_sigma_px} must be > 0")
        if not self.min_init_parallax_rad >= 0.0:
            raise ConfigError(f"MapperConfig.min_init_parallax_rad={self.min_init_parallax_rad} must be >= 0")
        if self.max_landmarks < 1 or self.max_new_per_frame < 0:
            raise ConfigError("MapperConfig: max_landmarks must be >= 1 and max_new_per_frame >= 0")
        if not 0.0 < self.ratio_test <= 1.0:
            raise ConfigError(f"MapperConfig.ratio_test={self.ratio_test} must be in (0, 1]")
