"""Where the sequences of a batch come from: a folder or URL, a generated world, or a worldgen scenario.

Three kinds of source, each resolved (rendered when needed) on the machine that starts the batch:

* a **path** to a recorded sequence (any layout ``run`` reads), or an fsspec URL (``s3://``, ``gs://``,
  ``file://`` ...) that each worker copies into its local cache before the run (:func:`local_copy`);
* a **generated world** of ``sequences/worlds`` (or a world file) along one of its trajectories, rendered
  into the world cache (:func:`vision_submaps.synthetic.generate.cached_sequence`);
* a **worldgen scenario** by key (V1–V6): ``../shared/worldgen`` is a second renderer, not written by this
  project; a scenario is rendered by its ``render_world.py`` into ``$VISION_SUBMAPS_VALIDATION_WORLDS``
  (default ``~/.cache/vision_submaps/worldgen``) unless a complete render is there already
  (:func:`worldgen_sequence`).

Workers read the resolved path: on a cluster of several machines it must be on a filesystem they all see
(the world caches too: set ``VISION_SUBMAPS_CACHE`` and ``VISION_SUBMAPS_VALIDATION_WORLDS`` to a shared
folder), or be a URL.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vision_submaps.core.errors import InputError, SequenceError

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
#: worldgen's scenario keys and the folder names its ``--all`` writes.
SCENARIOS = {
    "V1": "V1_two_rooms_direct",
    "V2": "V2_corridor_tee",
    "V3": "V3_cluttered_hall",
    "V4": "V4_three_rooms",
    "V5": "V5_long_corridor",
    "V6": "V6_out_and_back",
}


def worldgen_dir() -> Path:
    """worldgen's folder: ``$VISION_SUBMAPS_WORLDGEN`` or ``../shared/worldgen`` beside the repository."""
    return Path(os.environ.get("VISION_SUBMAPS_WORLDGEN", REPO.parent / "shared" / "worldgen"))


def default_worlds_dir() -> Path:
    """Where worldgen's renders are cached: ``$VISION_SUBMAPS_VALIDATION_WORLDS`` or the user cache."""
    env = os.environ.get("VISION_SUBMAPS_VALIDATION_WORLDS")
    return Path(env) if env else Path.home() / ".cache" / "vision_submaps" / "worldgen"


def scenario_folder(key: str, worlds: Path) -> Path:
    """The folder of scenario ``key`` in ``worlds``: the name ``--all`` writes, or the bare key if only that
    exists."""
    named = worlds / SCENARIOS[key]
    if named.exists():
        return named
    plain = worlds / key
    return plain if plain.exists() else named


def is_complete_render(folder: Path) -> bool:
    """Whether a worldgen render is complete (its truth and the right camera's index are written last)."""
    return (folder / "areas.csv").is_file() and (folder / "mav0" / "cam1" / "data.csv").is_file()


def worldgen_sequence(
    key: str, worlds: Path | None = None, jobs: int = 2, announce: Callable[[str], None] | None = None
) -> Path:
    """The sequence of worldgen scenario ``key``, rendered into ``worlds`` unless a complete render is there.

    Args:
        key: a key of :data:`SCENARIOS`.
        worlds: the cache of renders (default :func:`default_worlds_dir`).
        jobs: processes for rendering.
        announce: told one line before a render starts (default: logged).

    Raises:
        InputError: an unknown key, worldgen is not found (``$VISION_SUBMAPS_WORLDGEN``), or its render
            failed.
    """
    if key not in SCENARIOS:
        raise InputError(key, f"unknown worldgen scenario; expected one of {', '.join(SCENARIOS)}")
    worlds = worlds or default_worlds_dir()
    folder = scenario_folder(key, worlds)
    if is_complete_render(folder):
        return folder
    script = worldgen_dir() / "render_world.py"
    if not script.is_file():
        raise InputError(worldgen_dir(), "worldgen not found (set VISION_SUBMAPS_WORLDGEN)")
    folder = worlds / SCENARIOS[key]
    (announce or log.warning)(f"rendering {key} into {folder} ({jobs} processes) ...")
    done = subprocess.run(
        [sys.executable, str(script), "--scenario", key, "--out", str(folder), "--jobs", str(jobs)]
    )
    if done.returncode != 0 or not is_complete_render(folder):
        raise InputError(
            folder, f"worldgen's render of {key} failed (exit code {done.returncode}; its messages are above)"
        )
    return folder


def is_url(text: str) -> bool:
    """Whether ``text`` is a URL with a scheme (``s3://...``), not a local path."""
    scheme, sep, _ = text.partition("://")
    return bool(sep) and scheme.isidentifier() and len(scheme) > 1


def url_exists(url: str) -> bool:
    """Whether the URL names an existing file or folder (through fsspec).

    Raises:
        InputError: fsspec (or the filesystem's own package, e.g. ``s3fs``) is not installed.
    """
    fs, root = _filesystem(url)
    return bool(fs.exists(root))


def fetch_root() -> Path:
    """Where workers keep their copies of sequences read from URLs: ``$VISION_SUBMAPS_CACHE/fetched`` or
    ``~/.cache/vision_submaps/fetched``."""
    env = os.environ.get("VISION_SUBMAPS_CACHE")
    return (Path(env) if env else Path.home() / ".cache" / "vision_submaps") / "fetched"


def local_copy(source: str) -> Path:
    """A local path of a sequence folder or truth file: the path itself, or (for a URL) a copy
    ``fetch_root()/<name>-<hash>``, made on first use and atomically (a copy that was cut short is never
    used).

    Raises:
        SequenceError: the URL names nothing, or it cannot be copied.
    """
    if not is_url(source):
        return Path(source)
    fs, root = _filesystem(source)
    root = root.rstrip("/")
    out = fetch_root() / f"{Path(root).name}-{hashlib.sha256(source.encode()).hexdigest()[:12]}"
    if not out.exists():
        if not fs.exists(root):
            raise SequenceError(source, "no such file or folder")
        _fetch(fs, root, out)
    return out


def _fetch(fs: Any, root: str, out: Path) -> None:
    """Copy the folder or file ``root`` of ``fs`` to ``out`` through a hidden partial copy beside it."""
    partial = out.parent / f".{out.name}.partial-{uuid.uuid4().hex[:8]}"
    partial.parent.mkdir(parents=True, exist_ok=True)
    try:
        if fs.isdir(root):
            fs.get(root + "/", str(partial), recursive=True)
        else:
            fs.get(root, str(partial))
        partial.rename(out)
    except OSError as exc:
        if not out.exists():  # not another worker that finished the same copy first
            raise SequenceError(root, f"cannot copy it to {out} ({exc})") from exc
    finally:
        if partial.is_dir():
            shutil.rmtree(partial, ignore_errors=True)
        else:
            partial.unlink(missing_ok=True)


def _filesystem(url: str) -> tuple[Any, str]:
    try:
        from fsspec.core import url_to_fs
    except ImportError:
        raise InputError(url, "reading sequences from URLs needs fsspec (pip install fsspec)") from None
    try:
        return url_to_fs(url)  # type: ignore[no-any-return]
    except (ImportError, ValueError) as exc:
        raise InputError(url, f"cannot open this URL ({exc})") from None
