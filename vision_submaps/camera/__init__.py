"""The stereo rig model (intrinsics, extrinsics, rectification) and its file formats."""

from vision_submaps.camera.any_rig import RIG_FORMATS, read_any_rig
from vision_submaps.camera.dataset_rigs import (
    read_euroc_rig,
    read_kalibr_rig,
    read_kitti_rig,
    write_euroc_rig,
)
from vision_submaps.camera.opencv_yaml import read_rig, write_rig
from vision_submaps.camera.rig import DISTORTION_MODELS, Rectification, StereoRig, row_misalignment_px
from vision_submaps.camera.stereo_camera import StereoCamera

__all__ = [
    "DISTORTION_MODELS",
    "RIG_FORMATS",
    "Rectification",
    "StereoCamera",
    "StereoRig",
    "read_any_rig",
    "read_euroc_rig",
    "read_kalibr_rig",
    "read_kitti_rig",
    "read_rig",
    "row_misalignment_px",
    "write_euroc_rig",
    "write_rig",
]
