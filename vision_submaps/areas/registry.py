"""The registry of area detectors: :func:`make_area_detector` builds the one ``AreaConfig.detector`` names.

Its names are :data:`vision_submaps.areas.config.DETECTOR_NAMES`, which the configuration checks without
importing the detectors: the two spectral detectors (``default``, ``paper``) and the baselines of
:mod:`vision_submaps.areas.baselines` (``fixed_size``, ``frame_spectral``).
"""

from __future__ import annotations

from .baselines import BASELINES, FixedSizeDetector, FrameSpectralDetector, make_baseline
from .config import AreaConfig
from .detector import AreaDetector, PaperAreaDetector
from .persistent import PersistentAreaDetector

_REGISTRY: dict[str, type[AreaDetector]] = {
    "default": PersistentAreaDetector,
    "paper": PaperAreaDetector,
}


def detector_names() -> tuple[str, ...]:
    """Names accepted by ``AreaConfig.detector``: the spectral detectors, then the baselines."""
    return (*sorted(_REGISTRY), *BASELINES)


def make_area_detector(
    config: AreaConfig | None = None,
) -> AreaDetector | FixedSizeDetector | FrameSpectralDetector:
    """The detector named by ``config.detector`` (``default``, ``paper``, ``fixed_size``, ``frame_spectral``).

    Every one has the same ``update`` / ``restart`` interface (:class:`~vision_submaps.areas.detector.AreaDetector`).
    """
    cfg = config or AreaConfig()
    if cfg.detector in BASELINES:
        return make_baseline(cfg.detector, cfg, cfg.baselines)
    return _REGISTRY[cfg.detector](cfg)
