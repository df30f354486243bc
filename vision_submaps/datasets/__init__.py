"""Stereo image sequences: ``open_sequence`` and one reader per layout (EuRoC, KITTI, the project's)."""

from vision_submaps.datasets.base import FrameReader, FrameRef, GroundTruth, Sequence, StereoFrame
from vision_submaps.datasets.euroc import write_euroc
from vision_submaps.datasets.pairing import nearest_index
from vision_submaps.datasets.project import SequenceWriter, import_image_folders, read_sequence_yaml
from vision_submaps.datasets.sequence import LAYOUTS, detect_layout, open_sequence

__all__ = [
    "LAYOUTS",
    "FrameReader",
    "FrameRef",
    "GroundTruth",
    "Sequence",
    "SequenceWriter",
    "StereoFrame",
    "detect_layout",
    "import_image_folders",
    "nearest_index",
    "open_sequence",
    "read_sequence_yaml",
    "write_euroc",
]
