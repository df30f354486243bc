"""A batch plan: sequences × configurations, read from YAML (``vision-submaps batch PLAN.yaml``).

Every sequence with every configuration is one task, one ``run`` + ``evaluate`` written to
``DIR/<sequence>/<config-id>/``. A plan (every key but ``sequences`` optional)::

    sequences:
      - world: office_corridor        # a generated world (name or world file) along one trajectory
        trajectory: room_to_corridor  # default: the world's first trajectory
        frames: 70                    # render options: frames, stride, seed, camera (a mapping)
        stride: 4
      - worldgen: V4                  # a worldgen scenario by key (V1..V6)
      - path: ../data/MH_01           # a recorded sequence or an fsspec URL; relative to the plan file
        name: mh01                    # the folder name (default: the folder's own name)
        truth: ../data/MH_01_areas.csv  # the truth for evaluate (default: the sequence; none: no evaluation)
      - ../data/V1_02                 # a bare string: a path
    detectors: [default, paper]       # default: [default]
    set: [run.checkpoint_every=0]     # overrides of every configuration
    grid:                             # every combination of these values (or `settings:`, a list of
      areas.ncut_max: [0.2, 0.25]     #   override lists, one configuration each)
    max_frames: 200                   # process at most this many frames of each sequence

A configuration's id is ``<detector>-<hash>``, the hash of its whole :class:`PipelineConfig`
(:func:`config_id`): the same settings always give the same folder.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from vision_submaps.areas.registry import detector_names
from vision_submaps.core.config import apply_overrides, from_dict, to_dict
from vision_submaps.core.errors import ConfigError, InputError
from vision_submaps.run.pipeline import PipelineConfig

from .sources import SCENARIOS, is_url, url_exists, worldgen_sequence

PLAN_KEYS = {"sequences", "detectors", "set", "grid", "settings", "max_frames"}
SOURCE_KEYS = {
    "path": {"path", "name", "truth"},
    "world": {"world", "trajectory", "frames", "stride", "seed", "camera", "name", "truth"},
    "worldgen": {"worldgen", "name", "truth"},
}
NO_TRUTH = "none"


@dataclass(frozen=True)
class SequenceSource:
    """One sequence of a plan, as written there (:func:`resolve_source` turns it into a path).

    Attributes:
        name: the folder of its runs in the batch's output.
        kind: ``path``, ``world`` or ``worldgen``.
        location: the path or URL, the world's name or file, or the worldgen key.
        trajectory: the trajectory of a world (None: its first).
        render: render options of a world (``frames``, ``stride``, ``seed``, ``camera``).
        truth: the truth for the evaluation (None: the sequence itself; ``none``: not evaluated).
    """

    name: str
    kind: str
    location: str
    trajectory: str | None = None
    render: dict[str, Any] = field(default_factory=dict)
    truth: str | None = None


@dataclass(frozen=True)
class PlanConfig:
    """One configuration of a plan: its id and the overrides that make it from the defaults."""

    config_id: str
    detector: str
    overrides: tuple[str, ...]


@dataclass(frozen=True)
class Task:
    """One run + evaluation: a resolved sequence with one configuration (what a worker is sent).

    Attributes:
        sequence: the sequence's name (the first folder level of the output).
        source: the sequence's folder or URL, as the workers see it.
        truth: the truth source, or None for no evaluation.
        config_id: the configuration's id (the second folder level).
        overrides: the configuration as ``--set`` overrides of the defaults.
        max_frames: process at most this many frames.
        frontend_cache: a front-end cache folder the run reads and extends (``run_sequence``'s
            ``frontend_cache``), shared with the sequence's other configurations of the same front end; None:
            the run computes its own.
    """

    sequence: str
    source: str
    truth: str | None
    config_id: str
    overrides: tuple[str, ...]
    max_frames: int | None = None
    frontend_cache: str | None = None

    @property
    def key(self) -> str:
        """``<sequence>/<config-id>``: the task's folder below the output."""
        return f"{self.sequence}/{self.config_id}"

    def pipeline_config(self) -> PipelineConfig:
        """The run's configuration."""
        return from_dict(PipelineConfig, apply_overrides({}, list(self.overrides)))


@dataclass(frozen=True)
class Plan:
    """Sequences and configurations; :meth:`tasks` is every pair."""

    sequences: tuple[SequenceSource, ...]
    configs: tuple[PlanConfig, ...]
    max_frames: int | None = None
    path: Path | None = None

    def tasks(self, announce: Callable[[str], None] | None = None, jobs: int = 2) -> list[Task]:
        """Every sequence × configuration, sequence by sequence; the sequences resolved (rendered when not
        cached, with ``jobs`` processes; ``announce`` is told before a worldgen render)."""
        out = []
        for src in self.sequences:
            source, truth = resolve_source(src, announce, jobs)
            for c in self.configs:
                out.append(Task(src.name, source, truth, c.config_id, c.overrides, self.max_frames))
        return out


def config_id(cfg: PipelineConfig) -> str:
    """A short hash of a configuration: runs of one configuration share a folder name."""
    text = json.dumps(to_dict(cfg), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def load_plan(path: str | Path) -> Plan:
    """Read and check a plan file (see the module docstring).

    Raises:
        InputError: the file is missing or not YAML, an unknown key, a sequence that does not exist, two
            sequences or configurations with one name.
        ConfigError: an override or detector that is not a valid configuration (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "plan file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise InputError(path, f"not valid YAML ({exc})") from None
    return plan_from_dict(data, path)


def plan_from_dict(data: Any, path: Path) -> Plan:
    """A plan from its parsed YAML (``path``: the file, named in errors; relative paths are from its folder)."""
    if not isinstance(data, dict):
        raise InputError(path, "a plan must be a mapping with at least 'sequences'")
    unknown = sorted(set(data) - PLAN_KEYS)
    if unknown:
        raise InputError(path, f"unknown key '{unknown[0]}' (known: {', '.join(sorted(PLAN_KEYS))})")
    raw = data.get("sequences")
    if not isinstance(raw, list) or not raw:
        raise InputError(path, "'sequences' must be a non-empty list")
    sources = tuple(_source(entry, i, path) for i, entry in enumerate(raw))
    _unique([s.name for s in sources], "sequence", path, "give one a name:")
    max_frames = data.get("max_frames")
    if max_frames is not None and (not isinstance(max_frames, int) or max_frames < 1):
        raise InputError(path, f"max_frames must be a positive integer, got {max_frames!r}")
    configs = _configs(data, path)
    _unique([c.config_id for c in configs], "configuration", path, "the same settings twice")
    return Plan(sources, tuple(configs), max_frames, path)


def _unique(names: list[str], what: str, path: Path, hint: str) -> None:
    seen = set()
    for n in names:
        if n in seen:
            raise InputError(path, f"two {what}s named {n!r} ({hint})")
        seen.add(n)


def _source(entry: Any, i: int, path: Path) -> SequenceSource:
    """One entry of ``sequences``, checked (a path must exist)."""
    where = f"sequences[{i}]"
    if isinstance(entry, str):
        entry = {"path": entry}
    kinds = [k for k in SOURCE_KEYS if isinstance(entry, dict) and k in entry]
    if len(kinds) != 1:
        raise InputError(path, f"{where}: give exactly one of path, world or worldgen, got {entry!r}")
    kind = kinds[0]
    unknown = sorted(set(entry) - SOURCE_KEYS[kind])
    if unknown:
        raise InputError(
            path, f"{where}: unknown key '{unknown[0]}' (known: {', '.join(sorted(SOURCE_KEYS[kind]))})"
        )
    location = str(entry[kind])
    truth = entry.get("truth")
    if truth is not None and str(truth) != NO_TRUTH:
        truth = _existing(str(truth), f"{where}.truth", path)
    if kind == "path":
        location = _existing(location, where, path)
        name = entry.get("name") or Path(location.rstrip("/")).name
        return SequenceSource(str(name), kind, location, truth=truth)
    if kind == "worldgen":
        if location not in SCENARIOS:
            raise InputError(
                path, f"{where}: unknown worldgen scenario {location!r} (known: {', '.join(SCENARIOS)})"
            )
        return SequenceSource(str(entry.get("name") or location), kind, location, truth=truth)
    return _world_source(entry, where, path, truth)


def _world_source(entry: dict[str, Any], where: str, path: Path, truth: str | None) -> SequenceSource:
    from vision_submaps.synthetic.camera import CameraConfig
    from vision_submaps.synthetic.world_file import load_world

    world = str(entry["world"])
    if world.endswith((".yaml", ".yml")) and not Path(world).is_absolute():
        world = str((path.parent / world).resolve())
    try:
        w = load_world(world)
        trajectory = str(entry.get("trajectory") or w.trajectories[0].name)
        w.trajectory(trajectory)
        render: dict[str, Any] = {k: entry[k] for k in ("frames", "stride", "seed") if k in entry}
        if "camera" in entry:
            render["camera"] = from_dict(CameraConfig, dict(entry["camera"] or {}), "camera")
    except (ConfigError, InputError, TypeError, ValueError) as exc:
        raise InputError(path, f"{where}: {exc}") from None
    name = str(entry.get("name") or f"{w.name}-{trajectory}")
    return SequenceSource(name, "world", world, trajectory, render, truth)


def _existing(location: str, where: str, path: Path) -> str:
    """A path relative to the plan's folder (or a URL), which must exist."""
    if is_url(location):
        if not url_exists(location):
            raise InputError(path, f"{where}: {location} does not exist")
        return location
    p = Path(location).expanduser()
    p = p if p.is_absolute() else (path.parent / p)
    if not p.exists():
        raise InputError(path, f"{where}: {p} does not exist")
    return str(p.resolve())


def _configs(data: dict[str, Any], path: Path) -> list[PlanConfig]:
    """The configurations: every detector × every entry of the grid (or of ``settings``)."""
    detectors = data.get("detectors") or ["default"]
    if isinstance(detectors, str):
        detectors = [detectors]
    known = detector_names()
    for d in detectors:
        if d not in known:
            raise InputError(path, f"unknown detector {d!r} (known: {', '.join(known)})")
    common = _override_list(data.get("set") or [], "set", path)
    if "grid" in data and "settings" in data:
        raise InputError(path, "give either 'grid' or 'settings', not both")
    variants = _variants(data, path)
    configs = []
    for detector in detectors:
        for variant in variants:
            overrides = (f"areas.detector={detector}", *common, *variant)
            try:
                cfg = from_dict(PipelineConfig, apply_overrides({}, list(overrides)))
            except ConfigError as exc:
                raise ConfigError(f"{path}: {exc}") from None
            configs.append(PlanConfig(f"{detector}-{config_id(cfg)}", str(detector), overrides))
    return configs


def _variants(data: dict[str, Any], path: Path) -> list[tuple[str, ...]]:
    """The override lists of ``grid`` (every combination) or ``settings`` (as listed); one empty one without."""
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
            raise InputError(path, "'grid' must map each setting to a non-empty list of values")
        keys = list(grid)
        return [
            tuple(f"{k}={json.dumps(v)}" for k, v in zip(keys, values, strict=True))
            for values in itertools.product(*(grid[k] for k in keys))
        ]
    if "settings" in data:
        settings = data["settings"]
        if not isinstance(settings, list) or not settings:
            raise InputError(path, "'settings' must be a non-empty list of override lists")
        return [tuple(_override_list(s, f"settings[{i}]", path)) for i, s in enumerate(settings)]
    return [()]


def _override_list(raw: Any, where: str, path: Path) -> list[str]:
    """``KEY=VALUE`` strings from a list of them or a mapping of settings to values."""
    if isinstance(raw, dict):
        return [f"{k}={json.dumps(v)}" for k, v in raw.items()]
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(s, str) and "=" in s for s in raw):
        raise InputError(path, f"'{where}' must be a list of KEY=VALUE overrides or a mapping, got {raw!r}")
    return list(raw)


def resolve_source(
    src: SequenceSource, announce: Callable[[str], None] | None = None, jobs: int = 2
) -> tuple[str, str | None]:
    """The sequence's folder or URL (rendered into the cache when not there) and its truth source."""
    if src.kind == "path":
        location = src.location
    elif src.kind == "worldgen":
        location = str(worldgen_sequence(src.location, jobs=jobs, announce=announce))
    else:
        from vision_submaps.synthetic.generate import cached_sequence

        if src.trajectory is None:
            raise InputError(src.location, "a generated world needs a trajectory")
        location = str(cached_sequence(src.location, src.trajectory, **src.render))
    truth = None if src.truth == NO_TRUTH else (src.truth or location)
    return location, truth
