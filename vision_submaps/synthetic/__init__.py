"""Synthetic data with exact ground truth: rendered worlds, sequences and calibration boards."""

# Rendered indoor worlds (world.py, world_file.py, camera.py, scene.py, render.py, generate.py).
from .camera import CameraConfig, camera_poses, look_at
from .generate import cached_sequence, list_cases, render_sequence
from .render import project_points, render_stereo_pair, render_view
from .scene import RenderConfig, Scene, build_scene
from .world import World
from .world_file import list_worlds, load_world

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
