"""Synthetic worlds: geometry of the renderer, stereo disparity, ground truth, determinism and the sequence files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from vision_submaps.core.errors import ConfigError, InputError, OutputError, VisionSubmapsError
from vision_submaps.core.formats import read_tum
from vision_submaps.datasets.sequence import open_sequence
from vision_submaps.synthetic import generate as gen
from vision_submaps.synthetic.camera import CameraConfig, camera_path, camera_poses, check_clearance, look_at
from vision_submaps.synthetic.generate import (
    area_sequence,
    cached_sequence,
    landmark_rows,
    list_cases,
    render_sequence,
    transitions,
)
from vision_submaps.synthetic.render import project_points, render_stereo_pair
from vision_submaps.synthetic.scene import RenderConfig, build_scene
from vision_submaps.synthetic.world import obstacle_distance, wall_frame
from vision_submaps.synthetic.world_file import list_worlds, load_world

SMALL = CameraConfig(width=320, height=240, focal_px=200.0)
# Coarser textures build faster; geometry is unchanged.
FAST = RenderConfig(wall_texels_per_m=120.0, floor_texels_per_m=60.0, ceiling_texels_per_m=40.0)


@pytest.fixture(scope="module")
def office_scene():
    world = load_world("office_corridor")
    return world, build_scene(world, FAST)


def _frontal_pose(world, deco_kind: str = "picture", distance_m: float = 2.0):
    """Camera 2 m in front of the first decoration of a kind, looking straight at it, and its centre."""
    deco = next(d for d in world.decorations if d.kind == deco_kind)
    wf = wall_frame(world.area(deco.area), deco.side)
    centre = wf.point(wf.u_of(deco.at_m), deco.z_m)
    return look_at(centre + distance_m * wf.inward, centre), centre


# ---------------------------------------------------------------------------------------------- projection


def test_known_point_projects_where_expected():
    # Camera at (1, 2, 1.2) looking along +x: camera x = world -y, camera y = world -z, camera z = world +x.
    T = look_at([1.0, 2.0, 1.2], [5.0, 2.0, 1.2])
    uv, z = project_points(np.array([[4.0, 2.5, 1.0], [1.0, 2.0, 5.0]]), T, CameraConfig())
    assert z[0] == pytest.approx(3.0, abs=1e-12)
    assert uv[0, 0] == pytest.approx(400.0 * (-0.5 / 3.0) + 319.5, abs=1e-9)
    assert uv[0, 1] == pytest.approx(400.0 * (0.2 / 3.0) + 239.5, abs=1e-9)
    assert z[1] == pytest.approx(0.0, abs=1e-12)  # directly above the camera: on the principal plane


def test_rendered_depth_matches_projection_of_wall_point(office_scene):
    world, scene = office_scene
    T, centre = _frontal_pose(world)
    _, _, depth = render_stereo_pair(scene, T, SMALL, noise=False)
    uv, z = project_points(centre[None], T, SMALL)
    assert z[0] == pytest.approx(2.0, abs=1e-9)
    x, y = int(round(uv[0, 0])), int(round(uv[0, 1]))
    assert (x, y) == (160, 120)  # looking straight at it: the principal point (159.5, 119.5) rounded
    assert float(depth[y, x]) == pytest.approx(2.0, abs=2e-3)
    # Every pixel sees a surface in a closed world, and nothing is closer than the near plane.
    assert np.all(np.isfinite(depth)) and float(depth.min()) > 0.05


def test_depth_is_z_depth_of_a_plane(office_scene):
    # Facing a wall frontally, z-depth is the same at every pixel of the wall (not range along the ray).
    world, scene = office_scene
    T, _ = _frontal_pose(world, distance_m=1.5)
    _, _, depth = render_stereo_pair(scene, T, SMALL, noise=False)
    patch = depth[100:140, 130:190]
    assert float(np.abs(patch - 1.5).max()) < 1e-3


def _ncc_disparity(left: np.ndarray, right: np.ndarray, x: int, y: int, d0: float, half: int = 15) -> float:
    """Sub-pixel disparity at (x, y) by normalised cross-correlation and a parabola through the peak."""
    tpl = left[y - half : y + half + 1, x - half : x + half + 1].astype(np.float32)
    lo = int(np.floor(d0)) - 4
    strip = right[y - half : y + half + 1, x - half - lo - 8 : x + half - lo + 1].astype(np.float32)
    res = cv2.matchTemplate(strip, tpl, cv2.TM_CCOEFF_NORMED)[0]  # res[j]: right patch at x - lo - 8 + j
    j = int(np.argmax(res))
    assert 0 < j < len(res) - 1, "correlation peak at the edge of the search window"
    a, b, c = res[j - 1], res[j], res[j + 1]
    sub = 0.5 * (a - c) / (a - 2 * b + c)
    return float(lo + 8 - (j + sub))


@pytest.mark.parametrize("distance_m", [1.6, 3.0])
def test_disparity_of_wall_point_is_fb_over_z(office_scene, distance_m):
    world, scene = office_scene
    T, _ = _frontal_pose(world, distance_m=distance_m)
    cam = CameraConfig()  # full size: f = 400 px, b = 0.12 m
    left, right, depth = render_stereo_pair(scene, T, cam, noise=False)
    x, y = 320, 240
    Z = float(depth[y, x])
    expected = cam.focal_px * cam.baseline_m / Z
    assert Z == pytest.approx(distance_m, abs=2e-3)
    assert float(left[y - 15 : y + 16, x - 15 : x + 16].std()) > 10.0  # a textured patch (the photograph)
    measured = _ncc_disparity(left, right, x, y, expected)
    assert abs(measured - expected) < 0.25


# -------------------------------------------------------------------------------------------- ground truth


@pytest.mark.parametrize(
    ("world", "trajectory", "visited"),
    [
        ("office_corridor", "room_to_corridor", ["office", "corridor"]),
        ("two_rooms", "through", ["kitchen", "corridor", "library"]),
        ("two_rooms", "return", ["library", "corridor", "kitchen"]),
        ("ring", "loop", ["lab", "north_corridor", "meeting_room", "south_corridor", "lab"]),
        ("studio", "tour", ["studio"]),
    ],
)
def test_transitions_agree_with_trajectory_and_boxes(world, trajectory, visited):
    w = load_world(world)
    cam = CameraConfig()
    _, T = camera_poses(w.trajectory(trajectory), cam)
    xy = T[:, :2, 3]
    areas = area_sequence(w, xy)
    trans = transitions(areas)
    assert [areas[0]] + [b for _, _, b in trans] == visited
    for k, a, b in trans:
        # Frame k is the first one in the new box: k - 1 lies outside it and inside the old one.
        assert w.area(b).contains(*xy[k]) and not w.area(b).contains(*xy[k - 1])
        assert w.area(a).contains(*xy[k - 1])
        assert all(areas[j] == a for j in range(max(0, k - 5), k))
    # Camera height, wobble and heading stay within the documented bounds.
    assert np.all(np.abs(T[:, 2, 3] - 1.2) <= 0.015 + 1e-9)
    assert np.all(obstacle_distance(w, xy) >= w.min_clearance_m - 1e-9)


def test_every_shipped_case_is_valid_and_listed():
    cases = list_cases()
    assert len(cases) >= 5
    assert {"office_corridor", "two_rooms", "ring", "studio"} <= set(list_worlds())
    assert any(len(c.areas) == 1 for c in cases)  # a single room with no transition
    assert any(c.areas[0] == c.areas[-1] and len(c.areas) > 2 for c in cases)  # a loop back to the start
    for c in cases:
        w = load_world(c.world)
        assert check_clearance(w, w.trajectory(c.trajectory), CameraConfig()) >= 0.6


def test_every_validation_world_loads_and_is_walkable():
    # sequences/worlds/validation/README.md lists them with the number of areas each route visits.
    root = Path(__file__).resolve().parents[2] / "sequences" / "worlds" / "validation"
    readme = (root / "README.md").read_text()
    files = sorted(root.glob("*.yaml"))
    assert len(files) >= 14
    for f in files:
        w = load_world(f)
        assert f"`{f.stem}`" in readme, f"{f.name} is not in the README"
        for t in w.trajectories:
            assert check_clearance(w, t, CameraConfig()) >= w.min_clearance_m
            areas = area_sequence(w, camera_poses(t, CameraConfig(), 0)[1][:, :2, 3])
            # The no-split worlds stay in one area; every other route crosses at least one door.
            assert (len(transitions(areas)) == 0) == (f.stem in ("long_stay", "big_hall_alcoves")), f.name


def test_landmarks_lie_on_their_walls():
    w = load_world("two_rooms")
    rows = landmark_rows(w)
    centres = [r for r in rows if not r[2].endswith("_corner")]
    assert len(centres) == len(w.decorations)
    assert len(rows) == 5 * len(w.decorations)
    for (lid, area, kind, x, y, z), deco in zip(centres, w.decorations, strict=True):
        assert lid == deco.id and area == deco.area and kind == deco.kind
        box = w.area(area).box_m
        if not deco.is_furniture:
            on_x = min(abs(x - box[0]), abs(x - box[2])) < 1e-9
            on_y = min(abs(y - box[1]), abs(y - box[3])) < 1e-9
            assert on_x or on_y
            assert 0.0 < z < w.area(area).height_m


def test_camera_yaw_follows_path():
    w = load_world("studio")
    xy, yaw = camera_path(w.trajectory("tour"), CameraConfig())
    d = np.diff(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    err = np.angle(np.exp(1j * (yaw[:-1] - heading)))
    assert np.median(np.abs(err)) < np.deg2rad(5.0)


def test_camera_tilt_looks_down_at_the_given_angle():
    w = load_world("studio")
    still = {"pitch_wobble_deg": 0.0, "roll_wobble_deg": 0.0, "yaw_wobble_deg": 0.0, "bob_m": 0.0}
    _, level = camera_poses(w.trajectory("tour"), CameraConfig(**still))
    _, tilted = camera_poses(w.trajectory("tour"), CameraConfig(tilt_deg=12.0, **still))
    # The optical axis (camera z) points 12 degrees below the horizon, the image-down axis (camera y) 12 degrees
    # off the vertical towards the back; the positions and headings are the level camera's.
    assert np.allclose(tilted[:, 2, 2], -np.sin(np.deg2rad(12.0)), atol=1e-9)
    assert np.allclose(tilted[:, 2, 1], -np.cos(np.deg2rad(12.0)), atol=1e-9)
    assert np.allclose(level[:, 2, 2], 0.0, atol=1e-9)
    assert np.allclose(tilted[:, :3, 3], level[:, :3, 3])
    assert np.allclose(tilted[:, :3, 0], level[:, :3, 0], atol=1e-9)
    with pytest.raises(ConfigError, match="tilt_deg"):
        CameraConfig(tilt_deg=75.0)


# ------------------------------------------------------------------------------------------- determinism


def test_same_seed_gives_identical_images(office_scene):
    world, scene = office_scene
    _, T = camera_poses(world.trajectory("room_to_corridor"), SMALL, seed=3)
    a = render_stereo_pair(scene, T[10], SMALL, seed=5)
    b = render_stereo_pair(build_scene(load_world("office_corridor"), FAST), T[10], SMALL, seed=5)
    c = render_stereo_pair(scene, T[10], SMALL, seed=6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert not np.array_equal(a[0], c[0])  # the noise follows the seed
    assert np.abs(a[0].astype(int) - c[0].astype(int)).mean() < 3.0  # ... and is mild


def test_mser_counts_in_range_default_frames():
    """About 100-600 MSER regions (OpenCV defaults, grey 640x480) on a few frames of every world."""
    mser = cv2.MSER_create()
    cam = CameraConfig()
    for name in list_worlds():
        w = load_world(name)
        scene = build_scene(w)
        traj = w.trajectories[0]
        _, T = camera_poses(traj, cam)
        for i in np.linspace(0, len(T) - 1, 3).astype(int):
            left, _, _ = render_stereo_pair(scene, T[i], cam, seed=int(i))
            n = len(mser.detectRegions(left)[0])
            assert 100 <= n <= 600, f"{name}/{traj.name} frame {i}: {n} MSER regions"


@pytest.mark.slow
def test_mser_counts_in_range_every_case():
    mser = cv2.MSER_create()
    cam = CameraConfig()
    for c in list_cases():
        w = load_world(c.world)
        scene = build_scene(w)
        _, T = camera_poses(w.trajectory(c.trajectory), cam)
        counts = [
            len(mser.detectRegions(render_stereo_pair(scene, T[i], cam, seed=i)[0])[0])
            for i in range(0, len(T), 25)
        ]
        assert min(counts) >= 100 and max(counts) <= 600, (
            f"{c.world}/{c.trajectory}: {min(counts)}..{max(counts)}"
        )


# -------------------------------------------------------------------------------------- files and caching


@pytest.fixture(scope="module")
def small_sequence(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("seq") / "office"
    return render_sequence(
        "office_corridor",
        "room_to_corridor",
        out,
        stride=25,
        camera=SMALL,
        render=FAST,
        workers=1,
        depth_every=10,
    )


def test_written_sequence_has_layout_and_ground_truth(small_sequence):
    from vision_submaps.core.formats import read_csv, read_tum

    seq = small_sequence
    frames = read_csv(seq / "frames.csv", required=("frame", "timestamp_s", "left", "right"))
    n = len(frames)
    assert n == len(range(0, 525, 25))
    img = cv2.imread(str(seq / frames[3]["left"]), cv2.IMREAD_UNCHANGED)
    assert img.shape == (240, 320) and img.dtype == np.uint8
    t, T = read_tum(seq / "groundtruth" / "poses.tum")
    assert len(t) == n and float(t[1] - t[0]) == pytest.approx(25 / 20.0)
    areas = read_csv(seq / "groundtruth" / "areas.csv")
    trans = read_csv(seq / "groundtruth" / "transitions.csv")
    assert [r["area"] for r in areas][0] == "office" and areas[-1]["area"] == "corridor"
    assert len(trans) == 1 and trans[0]["from_area"] == "office" and trans[0]["to_area"] == "corridor"
    k = int(trans[0]["frame"])
    assert areas[k]["area"] == "corridor" and areas[k - 1]["area"] == "office"
    assert T[k][0, 3] >= 7.0 > T[k - 1][0, 3]  # the office/corridor wall is x = 7 m
    lms = read_csv(
        seq / "groundtruth" / "landmarks.csv", required=("id", "area", "kind", "x_m", "y_m", "z_m")
    )
    assert len(lms) == 5 * len(load_world("office_corridor").decorations)
    depths = sorted((seq / "groundtruth" / "depth").glob("*.npy"))
    assert [p.stem for p in depths] == ["000000", "000010", "000020"]
    d = np.load(depths[1])
    assert d.dtype == np.float32 and d.shape == (240, 320) and np.all(np.isfinite(d))
    assert not any(p.name.startswith(".") for p in seq.parent.iterdir())  # no partial folder left


def test_written_sequence_is_readable_by_open_sequence(small_sequence):
    seq = open_sequence(small_sequence)
    assert seq.layout == "vision_submaps"
    assert len(seq) == 21
    assert seq.rig.is_rectified
    assert seq.rig.focal_px == pytest.approx(200.0) and seq.rig.baseline_m == pytest.approx(0.12)
    assert seq.rig.cx_px == pytest.approx(159.5) and seq.rig.cy_px == pytest.approx(119.5)
    assert seq.rate_hz == pytest.approx(20.0 / 25, rel=1e-6)
    frame = seq.load(seq.frames[2])
    assert frame.left.shape == (240, 320)
    assert seq.groundtruth is not None and len(seq.groundtruth.timestamps_s) == 21


def test_render_refuses_existing_output_and_bad_frames(small_sequence, tmp_path):
    with pytest.raises(OutputError):
        render_sequence("office_corridor", "room_to_corridor", small_sequence, frames=2, camera=SMALL)
    with pytest.raises(ConfigError):
        render_sequence("office_corridor", "room_to_corridor", tmp_path / "x", frames=100000, camera=SMALL)
    with pytest.raises(ConfigError):
        render_sequence("office_corridor", "no_such_trajectory", tmp_path / "y", camera=SMALL)
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_interrupted_render_leaves_nothing_that_looks_complete(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = gen._render_frames

    def failing(indices):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(indices)

    monkeypatch.setattr(gen, "_render_frames", failing)
    with pytest.raises(KeyboardInterrupt):
        render_sequence("studio", "tour", tmp_path / "s", frames=20, camera=SMALL, render=FAST, workers=1)
    assert list(tmp_path.iterdir()) == []


def test_cached_sequence_renders_once(tmp_path, monkeypatch):
    monkeypatch.setenv("VISION_SUBMAPS_CACHE", str(tmp_path))
    kw: dict[str, Any] = dict(frames=3, camera=SMALL, render=FAST)
    p1 = cached_sequence("studio", "tour", **kw)
    assert p1.parent == tmp_path and p1.name.startswith("studio-tour-")
    assert (p1 / "frames.csv").is_file()

    def boom(*a, **k):
        raise AssertionError("rendered twice")

    monkeypatch.setattr(gen, "render_sequence", boom)
    assert cached_sequence("studio", "tour", **kw) == p1
    monkeypatch.undo()
    monkeypatch.setenv("VISION_SUBMAPS_CACHE", str(tmp_path))
    p2 = cached_sequence("studio", "tour", frames=3, seed=1, camera=SMALL, render=FAST)
    assert p2 != p1  # another parameter, another cache entry


# ------------------------------------------------------------------------------------------- world files


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "w.yaml"
    p.write_text(text)
    return p


_MINIMAL = """
areas:
  - {name: a, box_m: [0, 0, 4, 4]}
  - {name: b, box_m: [4, 1, 8, 3]}
doors:
  - {between: [a, b], width_m: 1.4}
trajectories:
  - {name: t, waypoints_m: [[1.5, 2], [7, 2]]}
"""


def test_minimal_world_loads_with_defaults(tmp_path):
    w = load_world(_write(tmp_path, _MINIMAL))
    assert [a.name for a in w.areas] == ["a", "b"]
    assert w.doors[0].side == "east" and w.doors[0].at_m == pytest.approx(2.0)
    assert check_clearance(w, w.trajectory("t"), CameraConfig()) == pytest.approx(0.7, abs=1e-3)  # door jamb


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (_MINIMAL.replace("{name: a,", "{name: a, colour: red,"), "unknown key"),
        (_MINIMAL.replace("[4, 1, 8, 3]", "[5, 1, 8, 3]"), "do not share a wall"),
        (_MINIMAL.replace("width_m: 1.4", "width_m: 3.0"), "leaves the shared wall"),
        (_MINIMAL.replace("[[1.5, 2], [7, 2]]", "[[1.5, 2], [9, 2]]"), "outside every area"),
        (
            _MINIMAL.replace(
                "trajectories:",
                "decorations:\n  - {kind: sofa, area: a, wall: north, at_m: 1, "
                "size_m: [1, 1]}\ntrajectories:",
            ),
            "unknown kind",
        ),
        ("areas: [", "cannot read"),
    ],
)
def test_malformed_world_files_name_the_problem(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        load_world(_write(tmp_path, text))


def test_path_too_close_to_a_wall_is_rejected(tmp_path):
    w = load_world(_write(tmp_path, _MINIMAL.replace("[[1.5, 2], [7, 2]]", "[[0.3, 2], [7, 2]]")))
    with pytest.raises(ConfigError, match="from a wall.*min_clearance_m"):
        check_clearance(w, w.trajectory("t"), CameraConfig())


def test_camera_that_would_leave_the_rooms_vertically_is_rejected(tmp_path):
    w = load_world(_write(tmp_path, _MINIMAL.replace("width_m: 1.4}", "width_m: 1.4, height_m: 1.9}")))
    t = w.trajectory("t")
    # Below the floor at the bottom of its rise and fall.
    with pytest.raises(ConfigError, match="bob_m 1.3 must be below camera.height_m 1.2"):
        CameraConfig(bob_m=1.3)
    # Through the 1.9 m door: 1.2 + 0.3 m clears it, 1.6 + 0.3 m does not. Within one room only the 2.6 m ceiling
    # counts: 2.0 + 0.5 m clears it, 2.2 + 0.4 m does not.
    assert check_clearance(w, t, CameraConfig(bob_m=0.3)) == pytest.approx(0.7, abs=1e-3)
    with pytest.raises(ConfigError, match="passes from 'a' into 'b'.*1.90 m above.*top of the door, 1.9 m"):
        check_clearance(w, t, CameraConfig(height_m=1.6, bob_m=0.3))
    one_room = load_world(_write(tmp_path, _MINIMAL.replace("[[1.5, 2], [7, 2]]", "[[1.5, 2], [3, 2]]")))
    assert check_clearance(one_room, one_room.trajectory("t"), CameraConfig(height_m=2.0, bob_m=0.5)) > 0.6
    with pytest.raises(ConfigError, match="in 'a' with the camera up to 2.60 m.*below the ceiling, 2.6 m"):
        check_clearance(one_room, one_room.trajectory("t"), CameraConfig(height_m=2.2, bob_m=0.4))


def test_render_workers_that_cannot_start_raise_instead_of_waiting(tmp_path):
    # Each spawned worker rebuilds the scene from the world file; without it every worker fails to start.
    src = _write(tmp_path, _MINIMAL)
    world = load_world(src)
    src.unlink()
    frames = [(i, np.eye(4), 1.0, False, i) for i in range(64)]
    with pytest.raises(VisionSubmapsError, match="worker processes ended"):
        gen._render_all({}, frames, world, FAST, workers=2, progress=None)


def test_render_from_a_script_without_main_guard_fails_with_a_hint(tmp_path):
    # The spawned workers re-run such a script, which tries to start workers of its own and fails; the parent
    # must report it, with the pose data of every frame to hand out (it once waited forever).
    import subprocess
    import sys

    script = tmp_path / "render_script.py"
    script.write_text(
        "from vision_submaps.synthetic.generate import render_sequence\n"
        f"render_sequence('studio', 'tour', {str(tmp_path / 'out')!r}, workers=2)\n"
    )
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1
    assert '__name__ == "__main__"' in proc.stderr.splitlines()[-1]
    assert not (tmp_path / "out").exists()
    assert list(tmp_path.glob(".out.partial-*")) == []  # nor a staged folder of a worker


def test_a_workers_own_error_reaches_the_caller_as_itself(tmp_path):
    # Output folders without left/ and right/: every frame fails to write, in the worker processes.
    frames = [(i, np.eye(4), 1.0, False, i) for i in range(40)]
    setup = {"cam": SMALL, "root": tmp_path}
    with pytest.raises(OutputError, match="cannot write images of frame"):
        gen._render_all(setup, frames, load_world("studio"), FAST, workers=2, progress=None)


def test_a_stride_keeps_the_full_rate_exposure(tmp_path, monkeypatch):
    seen: dict[int, list] = {}

    def capture(setup, frames, world, cfg, workers, progress):
        seen[len(seen)] = frames

    monkeypatch.setattr(gen, "_render_all", capture)
    # office_corridor changes exposure between its areas; the gains of every 5th frame are the full walk's.
    render_sequence("office_corridor", "room_to_corridor", tmp_path / "full", camera=SMALL)
    render_sequence("office_corridor", "room_to_corridor", tmp_path / "s5", stride=5, frames=80, camera=SMALL)
    full, strided = seen[0], seen[1]
    gain_full = np.array([f[2] for f in full])
    assert np.ptp(gain_full) > 0.05
    assert np.array_equal([f[2] for f in strided], gain_full[::5][:80])
    assert all(np.array_equal(a[1], b[1]) and a[4] == b[4] for a, b in zip(strided, full[::5], strict=False))


# --------------------------------------------------------------------------------------------------- CLI


def test_cli_generate_list_and_render(tmp_path):
    from vision_submaps.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["generate", "--list"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    listed = [c for c in list_cases() if f"{c.world} " in res.output and f" {c.trajectory} " in res.output]
    assert len(listed) >= 5
    out = tmp_path / "seq"
    res = runner.invoke(app, ["generate", "studio", "--out", str(out), "--frames", "2", "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert len(list((out / "left").glob("*.png"))) == 2
    res = runner.invoke(app, ["generate", "studio", "--out", str(out), "--frames", "2"])
    assert res.exit_code == 1 and "exists" in res.output
    res = runner.invoke(app, ["generate", "nowhere", "--out", str(tmp_path / "z")])
    assert res.exit_code == 1 and "unknown world" in res.output
    # Every 5th frame of the 20 Hz walk: 4 Hz, the frames of the full render's indices 0, 5, 10.
    slow = tmp_path / "slow"
    res = runner.invoke(
        app, ["generate", "studio", "--out", str(slow), "--frames", "3", "--stride", "5", "--workers", "1"]
    )
    assert res.exit_code == 0, res.output
    seq = open_sequence(slow)
    assert [f.timestamp_s for f in seq.frames] == pytest.approx([0.0, 0.25, 0.5])
    assert yaml.safe_load((slow / "sequence.yaml").read_text())["rate_hz"] == pytest.approx(4.0)
    full = render_sequence("studio", "tour", tmp_path / "full", frames=11, workers=1)
    # The same images as the full-rate render's frame 10 (pose, exposure and noise).
    assert np.array_equal(
        cv2.imread(str(slow / "left" / "000002.png")), cv2.imread(str(full / "left" / "000010.png"))
    )
    assert np.array_equal(
        read_tum(slow / "groundtruth" / "poses.tum")[1][2],
        read_tum(full / "groundtruth" / "poses.tum")[1][10],
    )
    # An error before the first frame prints no empty progress bar.
    close = _write(tmp_path, _MINIMAL.replace("[[1.5, 2], [7, 2]]", "[[0.3, 2], [7, 2]]"))
    res = runner.invoke(app, ["generate", str(close), "--out", str(tmp_path / "w")])
    assert res.exit_code == 1 and "min_clearance_m" in res.output and "pair" not in res.output


def assert_generate_refuses(tmp_path, option, cases):
    """``generate studio OPTION SETTING`` fails with exit code 1 and the message, and writes nothing, for each
    (setting, message)."""
    from vision_submaps.cli import app

    for setting, message in cases:
        res = CliRunner().invoke(app, ["generate", "studio", "--out", str(tmp_path / "x"), option, setting])
        assert res.exit_code == 1 and message in res.output, (setting, res.output)
        assert not (tmp_path / "x").exists()


def test_cli_generate_renders_the_camera_it_is_given(tmp_path):
    from vision_submaps.cli import app

    runner = CliRunner()
    out = tmp_path / "euroc_like"
    args = ["generate", "studio", "--out", str(out), "--frames", "2", "--workers", "1", "--layout", "euroc"]
    cam = ["--camera", "width=376", "--camera", "height=240", "--camera", "focal_px=229"]
    res = runner.invoke(app, [*args, *cam, "--camera", "baseline_m=0.11", "--camera", "rate_hz=10"])
    assert res.exit_code == 0, res.output
    seq = open_sequence(out)
    frame = seq.load(seq.frames[1])
    assert frame.left.shape == frame.right.shape == (240, 376)
    assert seq.rectified_rig.baseline_m == pytest.approx(0.11)
    assert seq.rectified_rig.P1[0, 0] == pytest.approx(229.0)
    assert [f.timestamp_s - seq.frames[0].timestamp_s for f in seq.frames] == pytest.approx([0.0, 0.1])
    # The image size, focal length and baseline change the images, not the walk.
    default = render_sequence(
        "studio", "tour", tmp_path / "d", frames=2, workers=1, camera=CameraConfig(rate_hz=10)
    )
    assert seq.groundtruth is not None
    assert np.allclose(
        seq.groundtruth.T_world_cam, read_tum(default / "groundtruth" / "poses.tum")[1], atol=1e-6
    )
    assert_generate_refuses(
        tmp_path,
        "--camera",
        [
            ("widht=3", "unknown configuration key 'camera.widht'"),
            ("focal_px=-1", "camera.focal_px must be a positive number"),
            ("width=abc", "camera.width: expected an integer"),
            ("cx_px=900", "camera.cx_px must lie in the image"),
            ("a.b=1", "--camera takes KEY=VALUE"),
        ],
    )


def test_cli_generate_renders_with_the_image_noise_it_is_given(tmp_path):
    from vision_submaps.cli import app

    runner = CliRunner()
    images = {}
    for noise in ("0", "6"):
        out = tmp_path / f"n{noise}"
        args = ["generate", "studio", "--out", str(out), "--frames", "1", "--workers", "1"]
        res = runner.invoke(app, [*args, "--render", f"noise_sigma_dn={noise}", "--render", "vignetting=0"])
        assert res.exit_code == 0, res.output
        seq = open_sequence(out)
        images[noise] = seq.load(seq.frames[0]).left.astype(np.float64)
    diff = images["6"] - images["0"]
    assert np.std(diff) == pytest.approx(6.0, rel=0.1)  # the same pose and scene; only the noise differs
    assert_generate_refuses(
        tmp_path,
        "--render",
        [
            ("nosie_sigma_dn=3", "unknown configuration key 'render.nosie_sigma_dn'"),
            ("noise_sigma_dn=-1", "render.noise_sigma_dn must be in [0, 100]"),
            ("vignetting=1.5", "render.vignetting must be in [0, 1)"),
            ("wall_texels_per_m=0", "render.wall_texels_per_m must be a positive number"),
        ],
    )
