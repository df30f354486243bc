"""Synthetic data with exact ground truth: rendered worlds, sequences and calibration boards."""

# Rendered indoor worlds (world.py, render.py, generate.py).
from .generate import cached_sequence, list_cases, render_sequence
from .render import RenderConfig, Scene, build_scene, project_points, render_stereo_pair, render_view
from .world import CameraConfig, World, camera_poses, list_worlds, load_world, look_at

__all__ = [
    "CameraConfig",
    "RenderConfig",
    "Scene",
    "World",
    "build_scene",
    "cached_sequence",
    "camera_poses",
    "list_cases",
    "list_worlds",
    "load_world",
    "look_at",
    "project_points",
    "render_sequence",
    "render_stereo_pair",
    "render_view",
]
