"""Front end: region landmarks (MSER ellipses), descriptors, stereo matching and triangulation."""

# The names below are imported on first use (PEP 562): ``import vision_submaps.frontend`` (and so every
# ``import vision_submaps.frontend.<module>``, the worker process included) loads no submodule, and torch and
# kornia are loaded only by the modules that describe regions, as before the re-exports.

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .config import RangeScanConfig, StereoConfig
    from .descriptors import DescriptorConfig, RegionDescriptor, describe_regions
    from .ellipses import ellipse_axes, ellipse_from_axes, ellipse_iou
    from .matching import StereoMatches, candidate_pairs, match_regions
    from .rectification import RectificationCheck, check_rectified
    from .regions import EllipseRegions, RegionConfig, as_grey_u8, detect_regions
    from .stereo import FrontendResult, StereoFrontend, match_and_triangulate
    from .triangulation import backprojection_jacobian, triangulate, triangulation_covariance

#: Public name -> the submodule that defines it.
_EXPORTS = {
    "RangeScanConfig": "config",
    "StereoConfig": "config",
    "DescriptorConfig": "descriptors",
    "RegionDescriptor": "descriptors",
    "describe_regions": "descriptors",
    "ellipse_axes": "ellipses",
    "ellipse_from_axes": "ellipses",
    "ellipse_iou": "ellipses",
    "StereoMatches": "matching",
    "candidate_pairs": "matching",
    "match_regions": "matching",
    "RectificationCheck": "rectification",
    "check_rectified": "rectification",
    "EllipseRegions": "regions",
    "RegionConfig": "regions",
    "as_grey_u8": "regions",
    "detect_regions": "regions",
    "FrontendResult": "stereo",
    "StereoFrontend": "stereo",
    "match_and_triangulate": "stereo",
    "backprojection_jacobian": "triangulation",
    "triangulate": "triangulation",
    "triangulation_covariance": "triangulation",
}

__all__ = [
    "DescriptorConfig",
    "EllipseRegions",
    "FrontendResult",
    "RangeScanConfig",
    "RectificationCheck",
    "RegionConfig",
    "RegionDescriptor",
    "StereoConfig",
    "StereoFrontend",
    "StereoMatches",
    "as_grey_u8",
    "backprojection_jacobian",
    "candidate_pairs",
    "check_rectified",
    "describe_regions",
    "detect_regions",
    "ellipse_axes",
    "ellipse_from_axes",
    "ellipse_iou",
    "match_and_triangulate",
    "match_regions",
    "triangulate",
    "triangulation_covariance",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
