"""Render a world trajectory into a sequence in the project's layout, with ground truth, and cache it.

Output (``sequences/README.md``)::

    OUT/sequence.yaml  rig.yaml  frames.csv  left/NNNNNN.png  right/NNNNNN.png
    OUT/groundtruth/poses.tum        T_world_leftcam per frame (OpenCV camera axes), TUM format
    OUT/groundtruth/areas.csv        frame,area
    OUT/groundtruth/transitions.csv  frame,from_area,to_area (first frame whose camera centre is in the new area)
    OUT/groundtruth/landmarks.csv    id,area,kind,x_m,y_m,z_m (decoration centres, then their corners)
    OUT/groundtruth/depth/NNNNNN.npy float32 (H, W) left-camera z-depth, metres, for every ``depth_every``-th frame
    OUT/groundtruth/world.yaml       copy of the world file; render.yaml: the render parameters

Ground truth lives only under ``groundtruth/``, which the pipeline never reads. The sequence is rendered into
a hidden sibling folder and renamed into place at the end, so an interrupted render never leaves a folder
that looks complete (a cached sequence is complete exactly when its folder exists).
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError, OutputError, VisionSubmapsError

from .camera import CameraConfig, _gaussian_smooth, camera_path, camera_poses, check_clearance
from .render import RENDER_VERSION, render_stereo_pair
from .scene import RenderConfig, Scene, build_scene
from .world import Trajectory, World, furniture_box, wall_frame
from .world_file import list_worlds, load_world

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
ProgressFn = Callable[[int, int], None]

#: Seconds over which the simulated auto-exposure adapts to a new area's brightness (Gaussian sigma).
EXPOSURE_ADAPT_S = 0.5
#: Every how many frames the left depth map is stored in groundtruth/depth/ (plus the last frame).
DEPTH_EVERY = 100


@dataclass(frozen=True)
class Case:
    """One world/trajectory pair, as listed by ``vision-submaps generate --list``."""

    world: str  # world name (file stem in sequences/worlds)
    trajectory: str  # trajectory name within the world
    description: str  # the trajectory's description
    n_frames: int  # frames at the default camera (20 fps)
    length_m: float  # path length, metres
    areas: tuple[str, ...]  # areas the camera centre passes through, in order (repeats when it comes back)


def area_sequence(world: World, xy: Array) -> list[str]:
    """Area of each floor-plan camera position (N, 2); raises ConfigError for a position outside every area."""
    out = []
    for k, p in enumerate(xy):
        a = world.area_at(float(p[0]), float(p[1]))
        if a is None:
            raise ConfigError(f"world {world.name!r}: frame {k} at {p.tolist()} lies outside every area")
        out.append(a)
    return out


def transitions(areas: list[str]) -> list[tuple[int, str, str]]:
    """(frame, from_area, to_area) for every frame whose area differs from the previous frame's."""
    return [(k, areas[k - 1], areas[k]) for k in range(1, len(areas)) if areas[k] != areas[k - 1]]


def list_cases(camera: CameraConfig | None = None) -> list[Case]:
    """Every world/trajectory pair shipped in ``sequences/worlds``."""
    cam = camera or CameraConfig()
    cases = []
    for name in list_worlds():
        w = load_world(name)
        for t in w.trajectories:
            xy, _ = camera_path(t, cam)
            areas = area_sequence(w, xy)
            visited = [areas[0]] + [b for _, _, b in transitions(areas)]
            length = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))
            cases.append(Case(name, t.name, t.description, len(xy), length, tuple(visited)))
    return cases


LandmarkRow = tuple[int, str, str, float, float, float]


def _row(lid: int, area: str, kind: str, p: Array) -> LandmarkRow:
    return (lid, area, kind, round(float(p[0]), 6), round(float(p[1]), 6), round(float(p[2]), 6))


def landmark_rows(world: World) -> list[LandmarkRow]:
    """Ground-truth landmark table: decoration centres (id = decoration id) then corners.

    A wall item's centre is the centre of its artwork on the wall; a piece of furniture's is the centre of its
    front face. Corner rows have kind ``<kind>_corner`` and id ``100000 + 4 * decoration_id + k`` (k = 0..3:
    top-left, top-right, bottom-right, bottom-left as seen from inside the area).
    """
    centres: list[LandmarkRow] = []
    corners: list[LandmarkRow] = []
    for d in world.decorations:
        if d.is_furniture:
            c, h = furniture_box(world, d)
            fl, fr = c[0], c[1]
            hh = float(h[0])
            pts = [np.array([*fl, hh]), np.array([*fr, hh]), np.array([*fr, 0.0]), np.array([*fl, 0.0])]
            centre = np.array([*(0.5 * (fl + fr)), hh / 2])
        else:
            wf = wall_frame(world.area(d.area), d.side)
            u = wf.u_of(d.at_m)
            w, h2 = d.size_m[0] / 2, d.size_m[1] / 2
            centre = wf.point(u, d.z_m)
            pts = [
                wf.point(u - w, d.z_m + h2),
                wf.point(u + w, d.z_m + h2),
                wf.point(u + w, d.z_m - h2),
                wf.point(u - w, d.z_m - h2),
            ]
        centres.append(_row(d.id, d.area, d.kind, centre))
        for k, p in enumerate(pts):
            corners.append(_row(100000 + 4 * d.id + k, d.area, f"{d.kind}_corner", p))
    return centres + corners


# ------------------------------------------------------------------------------------------- frame rendering

_WORKERS_ENDED = (
    "the rendering worker processes ended before finishing their frames (e.g. a script that renders without "
    'starting under `if __name__ == "__main__":` -- workers are spawned and re-run it); render in this '
    "process with workers=1 to see the cause"
)

# Per-process rendering state (scene, camera, output folder): set directly in the calling process, or by
# _worker_init in each worker.
_JOB: dict[str, Any] = {}

#: One frame to render: index, T_world_leftcam (4, 4), exposure gain, whether its depth map is kept, and the seed
#: of its image noise.
FrameJob = tuple[int, NDArray[np.float64], float, bool, int]


def _render_frames(frames: list[FrameJob]) -> int:
    job = _JOB
    scene: Scene = job["scene"]
    cam: CameraConfig = job["cam"]
    root: Path = job["root"]
    for i, pose, gain, keep_depth, noise_seed in frames:
        left, right, depth = render_stereo_pair(scene, pose, cam, gain=gain, seed=noise_seed)
        name = f"{i:06d}"
        if not (
            cv2.imwrite(str(root / "left" / f"{name}.png"), left)
            and cv2.imwrite(str(root / "right" / f"{name}.png"), right)
        ):
            raise OutputError(root, f"cannot write images of frame {i}")
        if keep_depth:
            np.save(root / "groundtruth" / "depth" / f"{name}.npy", depth)
    return len(frames)


def _worker_init(setup: dict[str, Any], world_path: str, cfg: RenderConfig) -> None:
    # Workers are spawned, not forked: OpenCV's thread pool does not survive fork(). Each worker rebuilds
    # the scene from the world file (deterministic, so identical to the parent's).
    cv2.setNumThreads(1)
    _JOB.clear()
    _JOB.update(setup, scene=build_scene(load_world(world_path), cfg))


def _render_all(
    setup: dict[str, Any],
    frames: list[FrameJob],
    world: World,
    cfg: RenderConfig,
    workers: int,
    progress: ProgressFn | None,
) -> None:
    """Render ``frames`` with ``setup`` (``cam``, ``root``), in ``workers`` spawned processes when
    there are enough frames."""
    chunk = 8
    n = len(frames)
    batches = [frames[s : s + chunk] for s in range(0, n, chunk)]
    done = 0
    if workers <= 1 or n <= 4 * chunk or world.source is None:
        _JOB.clear()
        _JOB.update(setup, scene=build_scene(world, cfg))
        try:
            for b in batches:
                done += _render_frames(b)
                if progress:
                    progress(done, n)
        finally:
            _JOB.clear()
        return
    # A process pool that reports dead workers (BrokenProcessPool) instead of replacing them: a worker that
    # cannot start (a script without a ``__main__`` guard re-runs itself in every spawned child) must end the
    # render with an error, not leave it waiting forever. The frames travel with their batches: a spawned
    # worker's start-up data stays small, as its start-up pipe must not fill (a parent writing more than the
    # pipe holds to a child that died waits forever).
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_worker_init, initargs=(setup, str(world.source), cfg)
    )
    try:
        futures = [pool.submit(_render_frames, b) for b in batches]
        for fut in as_completed(futures):
            done += fut.result()
            if progress:
                progress(done, n)
    except BrokenProcessPool as exc:
        raise VisionSubmapsError(_WORKERS_ENDED) from exc
    finally:
        # Workers exit on their own once the queue is empty (terminating them sends SIGTERM, which libraries
        # with their own signal handlers, glog in pycolmap, report as a crash); on an error the frames not
        # started yet are dropped.
        pool.shutdown(wait=True, cancel_futures=True)


def _default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def render_sequence(
    world_name_or_path: str | Path,
    trajectory: str,
    out_dir: str | Path,
    frames: int | None = None,
    seed: int = 0,
    overwrite: bool = False,
    stride: int = 1,
    camera: CameraConfig | None = None,
    render: RenderConfig | None = None,
    workers: int | None = None,
    depth_every: int = DEPTH_EVERY,
    progress: ProgressFn | None = None,
) -> Path:
    """Render one trajectory of a world into a stereo sequence with ground truth.

    Args:
        world_name_or_path: a world name (``vision-submaps generate --list``) or a world YAML file.
        trajectory: name of the trajectory in the world.
        out_dir: output folder (must not exist unless ``overwrite``).
        frames: render only the first ``frames`` frames (default: the whole trajectory).
        seed: seed of the camera wobble and the image noise (textures follow the world's own seed).
        overwrite: replace an existing ``out_dir``.
        stride: keep every ``stride``-th frame of the trajectory (timestamps keep their true times), for
            quick low-rate sequences; ``frames`` then counts the kept frames. A kept frame is the full-rate
            render's frame, pixel for pixel (pose, exposure adaptation, image noise).
        camera: stereo camera (default: 640x480, f = 400 px, baseline 0.12 m, 20 fps, 1.2 m high).
        render: renderer settings (default: grey images).
        workers: processes rendering frames (default: min(2, CPU count)). Workers are spawned (OpenCV's thread
            pool does not survive ``fork``), so a script calling this with several workers needs the usual
            ``if __name__ == "__main__":`` guard.
        depth_every: store the left depth map every this many frames (and the last frame).
        progress: called as ``progress(frames_done, frames_total)`` while rendering.

    Returns:
        The sequence folder ``out_dir``.

    Raises:
        OutputError: ``out_dir`` exists and ``overwrite`` is False, or cannot be written.
        ConfigError: unknown world/trajectory, a path too close to walls, or ``frames`` out of range.
    """
    from vision_submaps.core.formats import StagedFolder

    out = Path(out_dir)
    if out.exists() and not overwrite:
        raise OutputError(out, "output folder exists (use --overwrite to replace it)")
    cam = camera or CameraConfig()
    cfg = render or RenderConfig()
    world = load_world(world_name_or_path)
    traj: Trajectory = world.trajectory(trajectory)
    check_clearance(world, traj, cam)
    kept = _kept_frames(world, traj, cam, seed, stride, frames, depth_every)
    if (workers is None or workers > 1) and getattr(multiprocessing.current_process(), "_inheriting", False):
        # This process is a spawned worker re-running its parent's unguarded script (the flag multiprocessing's
        # own check reads): stop before staging a folder that the parent would then have to clean up.
        raise VisionSubmapsError(_WORKERS_ENDED)
    with StagedFolder(out, overwrite) as stage:
        tmp = stage.path
        for sub in ("left", "right", "groundtruth/depth"):
            (tmp / sub).mkdir(parents=True)
        log.info("rendering %s/%s: %d frames into %s", world.name, traj.name, len(kept.t), out)
        _render_all(dict(cam=cam, root=tmp), kept.jobs(), world, cfg, workers or _default_workers(), progress)
        _write_sequence_files(tmp, out, kept, world, traj.name, seed, stride, cam)
        params = render_params(world, traj.name, frames, seed, stride, cam, cfg)
        _write_ground_truth(tmp / "groundtruth", kept, world, params)
    return out


@dataclass(frozen=True)
class _KeptFrames:
    """The frames a render keeps, with what each needs: timestamps (n,) s, T_world_leftcam (n, 4, 4), exposure
    gains (n,), image-noise seeds (n,), areas, and the frames whose depth map is stored."""

    t: Array
    poses: Array
    gain: Array
    noise: NDArray[np.int64]
    areas: list[str]
    depth_frames: set[int]

    def jobs(self) -> list[FrameJob]:
        """One :data:`FrameJob` per kept frame."""
        return [
            (i, self.poses[i], float(self.gain[i]), i in self.depth_frames, int(self.noise[i]))
            for i in range(len(self.t))
        ]


def _kept_frames(
    world: World,
    traj: Trajectory,
    cam: CameraConfig,
    seed: int,
    stride: int,
    frames: int | None,
    depth_every: int,
) -> _KeptFrames:
    """The camera walk of ``traj`` at the full frame rate, cut down to every ``stride``-th frame and the first
    ``frames`` of those."""
    t, poses = camera_poses(traj, cam, seed)
    if stride < 1:
        raise ConfigError(f"stride must be >= 1, got {stride}")
    # The camera's exposure adapts over time at the full frame rate, and each frame's image noise has a seed of
    # its own: a stride keeps every stride-th frame of that walk, images included.
    areas_all = area_sequence(world, poses[:, :2, 3])
    gain = _gaussian_smooth(
        np.array([world.area(a).exposure for a in areas_all]), EXPOSURE_ADAPT_S * cam.rate_hz
    )
    keep = np.arange(0, len(t), stride)
    if frames is not None:
        if not 1 <= frames <= len(keep):
            raise ConfigError(f"frames must be in 1..{len(keep)} for {world.name}/{traj.name}, got {frames}")
        keep = keep[:frames]
    n = len(keep)
    depth_frames = set(range(0, n, max(1, depth_every))) | {n - 1}
    areas = [areas_all[k] for k in keep]
    return _KeptFrames(t[keep], poses[keep], gain[keep], seed * 1_000_003 + keep, areas, depth_frames)


def _write_sequence_files(
    root: Path,
    out: Path,
    kept: _KeptFrames,
    world: World,
    trajectory: str,
    seed: int,
    stride: int,
    cam: CameraConfig,
) -> None:
    """What the pipeline reads besides the images: rig.yaml (naming its final place ``out``), frames.csv and
    sequence.yaml, written into ``root``."""
    from vision_submaps.camera.opencv_yaml import write_rig
    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.core.formats import write_csv

    rig = StereoRig.rectified(
        cam.width, cam.height, cam.focal_px, cam.baseline_m, cam.cx, cam.cy, source=str(out / "rig.yaml")
    )
    write_rig(root / "rig.yaml", rig)
    names = [f"{i:06d}.png" for i in range(len(kept.t))]
    write_csv(
        root / "frames.csv",
        ("frame", "timestamp_s", "left", "right"),
        [(i, f"{kept.t[i]:.9f}", f"left/{nm}", f"right/{nm}") for i, nm in enumerate(names)],
    )
    meta = {
        "layout": "vision_submaps",
        "name": f"{world.name}-{trajectory}",
        "rig": "rig.yaml",
        "rectified": True,
        "n_frames": len(kept.t),
        "rate_hz": float(cam.rate_hz) / stride,
        "source": f"synthetic world {world.name}, trajectory {trajectory}, seed {seed}",
    }
    (root / "sequence.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def _write_ground_truth(gt: Path, kept: _KeptFrames, world: World, params: dict[str, Any]) -> None:
    """groundtruth/: poses.tum, areas.csv, transitions.csv, landmarks.csv, a copy of the world file and the
    render parameters ``params`` (render.yaml)."""
    from vision_submaps.core.formats import write_csv, write_tum

    write_tum(gt / "poses.tum", kept.t, kept.poses)
    write_csv(gt / "areas.csv", ("frame", "area"), list(enumerate(kept.areas)))
    write_csv(gt / "transitions.csv", ("frame", "from_area", "to_area"), transitions(kept.areas))
    write_csv(gt / "landmarks.csv", ("id", "area", "kind", "x_m", "y_m", "z_m"), landmark_rows(world))
    if world.source is not None:
        shutil.copyfile(world.source, gt / "world.yaml")
    (gt / "render.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def render_params(
    world: World,
    trajectory: str,
    frames: int | None,
    seed: int,
    stride: int,
    cam: CameraConfig,
    cfg: RenderConfig,
) -> dict[str, Any]:
    """The render's parameters: written to groundtruth/render.yaml and hashed by :func:`cache_key`."""
    return {
        "world": world.name,
        "trajectory": trajectory,
        "frames": frames,
        "seed": seed,
        "stride": stride,
        "camera": asdict(cam),
        "render": asdict(cfg),
        "render_version": RENDER_VERSION,
    }


# ------------------------------------------------------------------------------------------------------ cache


def cache_root() -> Path:
    """Folder of cached sequences: ``$VISION_SUBMAPS_CACHE`` or ``~/.cache/vision_submaps/worlds``."""
    env = os.environ.get("VISION_SUBMAPS_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "vision_submaps" / "worlds"


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vision-submaps")
    except PackageNotFoundError:
        return "0.0.0+unknown"


def cache_key(world: World, params: dict[str, Any]) -> str:
    """12-hex-digit hash of the world file, the render parameters (:func:`render_params`) and the package and
    renderer versions."""
    h = hashlib.sha256()
    h.update(world.source.read_bytes() if world.source is not None else world.name.encode())
    h.update(json.dumps(params, sort_keys=True).encode())
    h.update(_package_version().encode())
    return h.hexdigest()[:12]


def cached_sequence(
    world: str | Path,
    trajectory: str,
    frames: int | None = None,
    seed: int = 0,
    stride: int = 1,
    camera: CameraConfig | None = None,
    render: RenderConfig | None = None,
    progress: ProgressFn | None = None,
) -> Path:
    """The sequence of ``world``/``trajectory``, rendered on first use and reused afterwards.

    The cache folder is ``cache_root() / <world>-<trajectory>-<hash>`` where the hash covers the world file,
    every parameter and the package version, so editing a world or upgrading re-renders. The arguments are
    those of :func:`render_sequence`.

    Returns:
        The sequence folder (complete: folders only appear when their render finished).
    """
    cam = camera or CameraConfig()
    cfg = render or RenderConfig()
    w = load_world(world)
    w.trajectory(trajectory)
    key = cache_key(w, render_params(w, trajectory, frames, seed, stride, cam, cfg))
    out = cache_root() / f"{w.name}-{trajectory}-{key}"
    if out.is_dir():
        log.debug("using cached sequence %s", out)
        return out
    # Leftovers of renders that were killed (SIGKILL, power loss) more than a day ago.
    for stale in out.parent.glob(f".{out.name}.partial-*") if out.parent.is_dir() else []:
        if time.time() - stale.stat().st_mtime > 86400:
            shutil.rmtree(stale, ignore_errors=True)
    try:
        return render_sequence(
            world,
            trajectory,
            out,
            frames=frames,
            seed=seed,
            stride=stride,
            camera=cam,
            render=cfg,
            progress=progress,
        )
    except OutputError:
        if out.is_dir():  # another process finished the same render first
            return out
        raise
