"""Area detection: covisibility graph, normalized spectral cut, evidence, free space and the topological map."""

from .baselines import BASELINES, make_baseline
from .config import AreaConfig, BaselineConfig, BoundaryConfig, DoorwayConfig, FreeSpaceConfig, TopologyConfig
from .covisibility import CovisibilityGraph, SimilarityMatrix
from .detector import AreaDecision, AreaDetector, PaperAreaDetector
from .freespace import FreeSpace, FreeSpaceMap
from .inputs import AreaInput
from .persistent import PersistentAreaDetector
from .registry import detector_names, make_area_detector
from .spectral import Bisection, SpectralConfig, bisect, ncut_value
from .topology import RECOGNISED_EVENT, LocalMap, MapEdge, TopologicalMap

__all__ = [
    "BASELINES",
    "RECOGNISED_EVENT",
    "AreaConfig",
    "AreaDecision",
    "AreaDetector",
    "AreaInput",
    "BaselineConfig",
    "BoundaryConfig",
    "Bisection",
    "CovisibilityGraph",
    "FreeSpace",
    "DoorwayConfig",
    "FreeSpaceConfig",
    "FreeSpaceMap",
    "LocalMap",
    "MapEdge",
    "PaperAreaDetector",
    "PersistentAreaDetector",
    "SimilarityMatrix",
    "SpectralConfig",
    "TopologicalMap",
    "TopologyConfig",
    "bisect",
    "detector_names",
    "make_area_detector",
    "make_baseline",
    "ncut_value",
]
