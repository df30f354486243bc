"""The registry of area detectors: :func:`make_area_detector` builds the one ``AreaConfig.detector`` names.

Its names are :data:`vision_submaps.areas.config.DETECTOR_NAMES`, which the configuration checks without
importing the detectors.
"""

from __future__ import annotations

from .config import AreaConfig
from .detector import AreaDetector, PaperAreaDetector
from .persistent import PersistentAreaDetector

_REGISTRY: dict[str, type[AreaDetector]] = {
    "paper": PaperAreaDetector,
    "persistent": PersistentAreaDetector,
    "default": PersistentAreaDetector,
}


def detector_names() -> tuple[str, ...]:
    """Names accepted by ``AreaConfig.detector``."""
    return tuple(sorted(_REGISTRY))


def make_area_detector(config: AreaConfig | None = None) -> AreaDetector:
    """The detector named by ``config.detector`` ("paper", "persistent" or "default")."""
    cfg = config or AreaConfig()
    return _REGISTRY[cfg.detector](cfg)
