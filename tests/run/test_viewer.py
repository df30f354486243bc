"""Tests of the optional Rerun export (vision_submaps.run.viewer).

The pure helpers are tested always; the recorder tests skip when rerun-sdk (the ``viewer`` extra) is absent.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vision_submaps.core.errors import ConfigError, OutputError
from vision_submaps.frontend.ellipses import ellipse_from_axes
from vision_submaps.run.viewer import LOCAL_MAP_PALETTE, UNASSIGNED_COLOR, ellipse_polylines, local_map_colors


def _random_ellipses(
    rng: np.random.Generator, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    center = rng.uniform(0.0, 640.0, (n, 2))
    major = rng.uniform(2.0, 40.0, n)
    minor = major * rng.uniform(0.1, 1.0, n)
    angle = rng.uniform(-90.0, 90.0, n)
    return center, major, minor, angle


# -- ellipse_polylines ---------------------------------------------------------------------------------------


def test_ellipse_polylines_satisfy_the_ellipse_equation() -> None:
    rng = np.random.default_rng(0)
    center, major, minor, angle = _random_ellipses(rng, 50)
    poly = ellipse_polylines(center, major, minor, angle, n=16)
    assert poly.shape == (50, 17, 2) and poly.dtype == np.float64
    th = np.radians(angle)
    u = np.stack([np.cos(th), np.sin(th)], axis=1)  # major-axis direction, image x right / y down
    v = np.stack([-np.sin(th), np.cos(th)], axis=1)
    d = poly - center[:, None, :]
    q = (np.einsum("nkj,nj->nk", d, u) / major[:, None]) ** 2 + (
        np.einsum("nkj,nj->nk", d, v) / minor[:, None]
    ) ** 2
    np.testing.assert_allclose(q, 1.0, atol=1e-12)
    # Closed: the last vertex is the first one, exactly.
    np.testing.assert_array_equal(poly[:, -1], poly[:, 0])
    # The first vertex lies at the end of the major axis.
    np.testing.assert_allclose(poly[:, 0], center + major[:, None] * u, atol=1e-12)


def test_ellipse_polylines_match_the_region_shape_matrix() -> None:
    # The same angle convention as the region detector: (p - c)^T Σ^-1 (p - c) = 1 with Σ from the axes.
    rng = np.random.default_rng(1)
    center, major, minor, angle = _random_ellipses(rng, 30)
    poly = ellipse_polylines(center, major, minor, angle, n=32)
    sigma_inv = np.linalg.inv(ellipse_from_axes(major, minor, angle))
    d = poly - center[:, None, :]
    q = np.einsum("nki,nij,nkj->nk", d, sigma_inv, d)
    np.testing.assert_allclose(q, 1.0, atol=1e-9)


def test_ellipse_polylines_circle_and_empty() -> None:
    poly = ellipse_polylines(np.array([[10.0, 20.0]]), np.array([5.0]), np.array([5.0]), np.array([0.0]), n=4)
    expected = np.array([[15.0, 20.0], [10.0, 25.0], [5.0, 20.0], [10.0, 15.0], [15.0, 20.0]])
    np.testing.assert_allclose(poly[0], expected, atol=1e-12)
    empty = ellipse_polylines(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))
    assert empty.shape == (0, 33, 2)


def test_ellipse_polylines_rejects_bad_input() -> None:
    with pytest.raises(ConfigError, match="n must be >= 3"):
        ellipse_polylines(np.zeros((1, 2)), np.ones(1), np.ones(1), np.zeros(1), n=2)
    with pytest.raises(ConfigError, match="expected center"):
        ellipse_polylines(np.zeros((2, 2)), np.ones(3), np.ones(3), np.zeros(3))


def test_local_map_colors_are_stable() -> None:
    colors = local_map_colors(np.array([0, 1, 10, -1, 3, 0]))
    np.testing.assert_array_equal(colors[0], LOCAL_MAP_PALETTE[0])
    np.testing.assert_array_equal(colors[2], LOCAL_MAP_PALETTE[0])  # the palette wraps
    np.testing.assert_array_equal(colors[5], colors[0])
    np.testing.assert_array_equal(colors[3], UNASSIGNED_COLOR)
    assert not np.array_equal(colors[0], colors[1])


# -- missing dependency ----------------------------------------------------------------------------------


def test_missing_rerun_names_the_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from vision_submaps.run import viewer

    monkeypatch.setitem(sys.modules, "rerun", None)  # makes `import rerun` raise ImportError
    with pytest.raises(ConfigError, match=re.escape('pip install "vision-submaps[viewer]"')):
        viewer.RerunRecorder(tmp_path / "run.rrd")
    assert not (tmp_path / "run.rrd").exists()


# -- recording (needs rerun-sdk) ---------------------------------------------------------------------------


def _record(path: Path, n_frames: int = 5, t0_s: float = 0.0, **kwargs: object) -> None:
    from vision_submaps.run.viewer import RerunRecorder

    rng = np.random.default_rng(2)
    K = np.array([[400.0, 0.0, 160.0], [0.0, 400.0, 120.0], [0.0, 0.0, 1.0]])
    with RerunRecorder(path, **kwargs) as rec:  # type: ignore[arg-type]
        for f in range(n_frames):
            left = rng.integers(0, 256, (240, 320), dtype=np.uint8)
            ellipses = _random_ellipses(rng, 20)
            T_world_cam = np.eye(4)
            T_world_cam[:3, 3] = [0.1 * f, 0.0, 0.05 * f]
            local_map = 0 if f < 3 else 1
            ncut = float("nan") if f == 0 else 0.2 + 0.05 * f
            matched = rng.random(20) < 0.5
            rec.log_frame(
                f, t0_s + 0.05 * f, left, ellipses, matched, T_world_cam, local_map, ncut, 0.3, f == 3, K
            )
            rec.log_landmarks(
                f, rng.normal(size=(30, 3)), np.repeat([0, 1, 2], 10), np.arange(30, dtype=np.int64)
            )


def _read_back(path: Path) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """Per entity path, its components and its time-line types, read with the rerun CLI of rerun-sdk."""
    out = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "print", "-vv", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if out.returncode != 0:
        pytest.skip(f"cannot read the recording back with `rerun rrd print`: {out.stderr[-300:]}")
    components: dict[str, set[str]] = {}
    time_types: dict[str, set[str]] = {}
    for block in out.stdout.split("Chunk(")[1:]:
        head = re.search(r"with \d+ rows \([^)]*\) - (/\S+)", block)
        if head is None:
            continue
        entity = head.group(1)
        components.setdefault(entity, set()).update(re.findall(r"component: (\S+)", block))
        time_types.setdefault(entity, set()).update(re.findall(r"type: (Timestamp|Duration)\(ns\)", block))
    return components, time_types


def test_record_five_frames(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    path = tmp_path / "run.rrd"
    _record(path, image_every=2)
    assert path.is_file() and path.stat().st_size > 10_000  # three 320x240 noise images alone exceed this
    components, time_types = _read_back(path)
    for entity, component in [
        ("/world", "ViewCoordinates:xyz"),
        ("/world/camera", "Transform3D:translation"),
        ("/world/camera", "Transform3D:mat3x3"),
        ("/world/camera/image", "Pinhole:image_from_camera"),
        ("/world/camera/image", "EncodedImage:blob"),
        ("/world/camera/image/ellipses", "LineStrips2D:strips"),
        ("/world/camera/image/ellipses", "LineStrips2D:colors"),
        ("/world/trajectory/0", "LineStrips3D:strips"),
        ("/world/trajectory/1", "LineStrips3D:strips"),  # a new chunk for the second local map
        ("/world/landmarks", "Points3D:positions"),
        ("/world/landmarks", "Points3D:colors"),
        ("/world/landmarks", "landmark_id"),
        ("/world/new_areas", "Points3D:positions"),
        ("/metrics/ncut", "Scalars:scalars"),
        ("/metrics/lambda2", "Scalars:scalars"),
        ("/events", "TextLog:text"),
    ]:
        assert entity in components, f"{entity} missing from {sorted(components)}"
        assert component in components[entity], f"{entity} has {sorted(components[entity])}"
    assert "/world/trajectory/2" not in components  # five frames, two local maps: two chunks
    # Timestamps from 0 s are durations (the log_time line is always a Timestamp).
    assert time_types["/world/camera"] == {"Timestamp", "Duration"}


def test_record_raw_images_and_unix_time(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    path = tmp_path / "raw.rrd"
    _record(path, n_frames=2, t0_s=1_403_636_579.76, jpeg_quality=None)
    assert path.stat().st_size > 2 * 320 * 240  # raw grey pixels are stored as they are
    components, time_types = _read_back(path)
    assert "Image:buffer" in components["/world/camera/image"]
    assert "EncodedImage:blob" not in components["/world/camera/image"]
    assert time_types["/world/camera"] == {"Timestamp"}  # EuRoC-style Unix times are shown as dates


def test_recorder_rejects_bad_parameters_and_input(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    from vision_submaps.run.viewer import RerunRecorder

    with pytest.raises(ConfigError, match="image_every"):
        RerunRecorder(tmp_path / "a.rrd", image_every=0)
    with pytest.raises(ConfigError, match="jpeg_quality"):
        RerunRecorder(tmp_path / "a.rrd", jpeg_quality=0)
    with pytest.raises(OutputError, match="folder does not exist"):
        RerunRecorder(tmp_path / "missing" / "a.rrd")
    rec = RerunRecorder(tmp_path / "b.rrd")
    K = np.eye(3)
    ell = (np.zeros((2, 2)), np.ones(2), np.ones(2), np.zeros(2))
    img = np.zeros((10, 10), dtype=np.uint8)
    with pytest.raises(ConfigError, match="matched_mask has 1 entries for 2 ellipses"):
        rec.log_frame(0, 0.0, img, ell, np.ones(1, dtype=bool), np.eye(4), 0, 0.5, 0.1, False, K)
    with pytest.raises(ConfigError, match=r"T_world_cam \(4, 4\)"):
        rec.log_frame(0, 0.0, img, ell, np.ones(2, dtype=bool), np.eye(3), 0, 0.5, 0.1, False, K)
    with pytest.raises(ConfigError, match="expected"):
        rec.log_landmarks(0, np.zeros((3, 3)), np.zeros(2, dtype=np.int64), np.zeros(3, dtype=np.int64))
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(ConfigError, match="after close"):
        rec.log_frame(0, 0.0, img, ell, np.ones(2, dtype=bool), np.eye(4), 0, 0.5, 0.1, False, K)
