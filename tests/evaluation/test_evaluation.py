"""Evaluation maths: transition matching, trajectory alignment and errors, partition scores, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vision_submaps.core.errors import InputError
from vision_submaps.core.geometry import se3, so3_exp, so3_log
from vision_submaps.evaluation import (
    EvaluationConfig,
    match_transitions,
    partition_scores,
    read_results,
    read_truth,
    split_consistency,
    trajectory_errors,
    umeyama_alignment,
)


def test_transition_matching_in_metres() -> None:
    travelled = np.arange(200, dtype=np.float64) * 0.05  # 5 cm per frame
    out = match_transitions(
        np.array([48, 120, 190]), np.array([40, 100]), travelled, EvaluationConfig(tolerance_m=1.0)
    )
    # 48 is 0.4 m late for 40 (match); 120 is 1.0 m late for 100 (match at the tolerance); 190 is a false split.
    assert [e["detected_frame"] for e in out["per_transition"]] == [48, 120]
    assert out["per_transition"][0]["error_m"] == pytest.approx(0.4)
    assert out["per_transition"][1]["error_frames"] == 20
    assert out["false_splits"] == [190] and out["missed"] == []
    assert out["precision"] == pytest.approx(2 / 3) and out["recall"] == 1.0
    assert out["f1"] == pytest.approx(0.8)
    assert out["median_abs_error_m"] == pytest.approx(0.7)


def test_transition_matching_is_one_to_one_and_handles_empty() -> None:
    travelled = np.arange(100, dtype=np.float64) * 0.1
    out = match_transitions(np.array([50, 51]), np.array([50]), travelled)
    assert out["per_transition"][0]["detected_frame"] == 50 and out["false_splits"] == [51]
    none = match_transitions(np.array([], dtype=np.int64), np.array([], dtype=np.int64), travelled)
    assert none["f1"] == 1.0 and none["precision"] == 1.0
    missed = match_transitions(np.array([], dtype=np.int64), np.array([30]), travelled)
    assert missed["f1"] == 0.0 and missed["missed"] == [30]
    frames = match_transitions(np.array([33]), np.array([30]), None, EvaluationConfig(tolerance_frames=5))
    assert frames["recall"] == 1.0 and frames["per_transition"][0]["error_m"] is None
    with pytest.raises(InputError, match="tolerance in frames"):
        match_transitions(np.array([33]), np.array([30]), None)


def test_umeyama_and_trajectory_errors() -> None:
    rng = np.random.default_rng(0)
    true = np.stack(
        [se3(so3_exp([0, 0.02 * k, 0]), [0.05 * k, 0.01 * np.sin(k / 5), 0.02 * k]) for k in range(100)]
    )
    T_off = se3(so3_exp([0.1, -0.3, 0.2]), [1.0, -2.0, 0.5])
    est = np.stack([T_off @ T for T in true])
    A = umeyama_alignment(est[:, :3, 3], true[:, :3, 3])
    assert np.allclose(A, np.linalg.inv(T_off), atol=1e-9)
    err = trajectory_errors(est, true, delta=10)
    assert err["ate_rmse_m"] < 1e-9 and err["rpe_trans_rmse_m"] < 1e-9
    noisy = est.copy()
    noisy[:, :3, 3] += rng.normal(0, 0.01, (100, 3))
    err = trajectory_errors(noisy, true)
    assert 0.012 < err["ate_rmse_m"] < 0.022  # sqrt(3) * 1 cm, minus what the alignment absorbs


def test_partition_scores() -> None:
    true_pos = np.array([[0, 0, 0], [0.1, 0, 0], [5, 0, 0], [5.1, 0, 0]], dtype=float)
    areas = np.array(["room", "room", "corridor", "corridor"])
    est = true_pos + 0.02
    perfect = partition_scores(est, np.array([0, 0, 1, 1]), true_pos, areas, 0.3)
    assert perfect["ari"] == pytest.approx(1.0) and perfect["nmi"] == pytest.approx(1.0)
    mixed = partition_scores(np.vstack([est, [[20, 0, 0]]]), np.array([0, 1, 0, 1, 0]), true_pos, areas, 0.3)
    assert mixed["ari"] < 0.1 and mixed["n_unmatched"] == 1


def test_annotation_file_and_bad_results(tmp_path: Path) -> None:
    ann = tmp_path / "areas.csv"
    ann.write_text("frame,area\n0,lab\n40,lab\n41,corridor\n90,office\n")
    truth = read_truth(ann)
    assert truth.transitions == [(41, "lab", "corridor"), (90, "corridor", "office")]
    assert truth.positions_m is None
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="frames.csv not found"):
        read_results(tmp_path / "empty")
    with pytest.raises(InputError, match="not found"):
        read_truth(tmp_path / "missing_sequence")


def test_split_consistency_spread() -> None:
    def rep(name: str, frame: int, pos: list[float]) -> dict[str, object]:
        return {
            "results": name,
            "transitions": {
                "per_transition": [{"detected_frame": frame, "from_area": "room", "to_area": "corridor"}]
            },
            "split_positions_m": [{"frame": frame, "position_m": pos}],
        }

    out = split_consistency([rep("a", 10, [1.0, 2.0, 1.2]), rep("b", 30, [1.3, 2.4, 1.2])])
    assert out["room->corridor"]["spread_m"] == pytest.approx(0.5)


def test_loop_reentered() -> None:
    from vision_submaps.evaluation.experiments import loop_reentered

    areas = np.array(["lab"] * 5 + ["hall"] * 5 + ["lab"] * 5)
    assert loop_reentered(np.array([0] * 6 + [1] * 5 + [0] * 4), areas) is True
    assert loop_reentered(np.array([0] * 6 + [1] * 5 + [2] * 4), areas) is False  # a third map for the lab
    assert loop_reentered(np.zeros(15, dtype=np.int64), areas) is False  # never left the first map
    assert loop_reentered(np.zeros(10, dtype=np.int64), areas[:10]) is None  # no revisit


def test_recognition_of_a_young_map_is_not_a_transition(tmp_path: Path) -> None:
    import json

    from vision_submaps.evaluation.evaluate import evaluate_results

    ann = tmp_path / "areas.csv"
    ann.write_text("frame,area\n0,lab\n41,corridor\n90,lab\n")
    res = tmp_path / "results"
    res.mkdir()
    change = {42: 1, 91: 2, 96: 0}  # split into the corridor, split back into the lab, lab map recognised
    events = {42: "split", 91: "split", 96: "recognised"}

    def write_frames() -> None:
        rows, active = ["frame,timestamp_s,new_area,event,local_map"], 0
        for f in range(120):
            active = change.get(f, active)
            rows.append(f"{f},{0.05 * f:.3f},{int(f in change)},{events.get(f, 'no_cut')},{active}")
        (res / "frames.csv").write_text("\n".join(rows) + "\n")

    write_frames()
    eye = np.eye(4).tolist()
    edges = [
        {"from": 0, "to": 1, "frame": 42, "kind": "new", "entered_frame": 40, "T_from_to": eye},
        {"from": 1, "to": 2, "frame": 91, "kind": "new", "T_from_to": eye},
        {"from": 2, "to": 0, "frame": 96, "kind": "recognised", "T_from_to": eye},
    ]
    lm_path = res / "local_maps.json"
    lm_path.write_text(json.dumps({"active_map": 0, "local_maps": [], "edges": edges}))
    cfg = EvaluationConfig(tolerance_frames=3)
    report = evaluate_results(res, ann, cfg)
    t = report["transitions"]
    assert report["recognitions"] == [96]
    # The split decided at 42 dated its entry at 40; an edge without a dating counts at its decision frame.
    assert [e["detected_frame"] for e in t["per_transition"]] == [40, 91]
    assert report["decisions"] == [
        {"decided_frame": 42, "entered_frame": 40},
        {"decided_frame": 91, "entered_frame": 91},
    ]
    assert t["false_splits"] == [] and t["f1"] == pytest.approx(1.0)
    # The same change recorded as an ordinary re-entry counts as a detection (here a false split).
    edges[2]["kind"] = "revisit"
    events[96] = "reenter"
    write_frames()
    lm_path.write_text(json.dumps({"active_map": 0, "local_maps": [], "edges": edges}))
    t = evaluate_results(res, ann, cfg)["transitions"]
    assert t["false_splits"] == [96]
    # Recognitions are told by the event column: without local_maps.json (no dating) the split frames count.
    events[96] = "recognised"
    write_frames()
    lm_path.unlink()
    report = evaluate_results(res, ann, cfg)
    assert report["recognitions"] == [96] and report["transitions"]["false_splits"] == []
    assert [e["detected_frame"] for e in report["transitions"]["per_transition"]] == [42, 91]


def test_truth_of_a_euroc_recording_with_an_area_annotation(
    tmp_path: Path, small_ring_loop: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from vision_submaps.datasets import open_sequence, write_euroc

    src_dir = small_ring_loop
    out = write_euroc(open_sequence(src_dir), tmp_path / "euroc")
    truth, ref = read_truth(out), read_truth(src_dir)
    assert truth.transitions == ref.transitions == [(4, "lab", "north_corridor")]
    assert truth.positions_m is not None and ref.positions_m is not None
    assert np.allclose(truth.positions_m, ref.positions_m, atol=1e-9)
    assert np.allclose(truth.timestamps_s, ref.timestamps_s, atol=1e-9)
    assert truth.frame_areas is not None and list(truth.frame_areas[3:5]) == ["lab", "north_corridor"]
    # The same areas keyed by timestamp (EuRoC's nanoseconds, or seconds) give the same truth; the annotated
    # times need not be the frames' exactly.
    stamps = [round(f.timestamp_s * 1e9) for f in open_sequence(out).frames]
    areas = list(truth.frame_areas)
    (out / "areas.csv").write_text(
        "#timestamp [ns],area\n"
        + "".join(f"{t + 3_000_000},{a}\n" for t, a in zip(stamps, areas, strict=True))
    )
    by_ns = read_truth(out)
    assert by_ns.transitions == truth.transitions and list(by_ns.frame_areas) == areas
    (out / "areas.csv").write_text(
        f"timestamp_s,area\n{stamps[0] * 1e-9:.3f},lab\n{stamps[4] * 1e-9 - 0.01:.3f},hall\n"
    )
    assert read_truth(out).transitions == [(4, "lab", "hall")]
    (out / "areas.csv").write_text(f"timestamp,area\n0.0,lab\n{stamps[-1] * 1e-9 + 60:.3f},hall\n")
    with pytest.raises(InputError, match=r"areas.csv: 1 annotated time\(s\) match no frame"):
        read_truth(out)
    # Frame numbers of a recording whose pairing skipped a frame count the kept frames: said in a warning.
    # (A first comment line without columns stays a comment.)
    (out / "areas.csv").write_text("# annotated by hand\nframe,area\n0,lab\n4,north_corridor\n")
    first_right = sorted((out / "mav0" / "cam1" / "data").iterdir())[0]
    first_right.unlink()
    with caplog.at_level("WARNING", logger="vision_submaps.evaluation.truth"):
        assert read_truth(out).transitions == [(4, "lab", "north_corridor")]
    assert (
        "frames were skipped while pairing the recording" in caplog.text and "timestamp column" in caplog.text
    )
    (out / "areas.csv").unlink()
    with pytest.raises(InputError, match="no area annotation"):
        read_truth(out)
    with pytest.raises(InputError, match="not a recording"):
        read_truth(tmp_path)


def test_truth_of_a_raw_recording_is_the_rectified_left_camera(tmp_path: Path) -> None:
    """A raw rig's ground truth (raw left camera) is scored as the rectified left camera of trajectory.tum."""
    import cv2

    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.core.formats import write_tum
    from vision_submaps.core.geometry import se3_inverse
    from vision_submaps.datasets import SequenceWriter, open_sequence, write_euroc
    from vision_submaps.evaluation.evaluate import evaluate_results

    K = np.array([[110.0, 0.0, 81.0], [0.0, 108.0, 58.5], [0.0, 0.0, 1.0]])
    rig = StereoRig(
        K,
        np.zeros(4),
        K,
        np.zeros(4),
        so3_exp([0.01, -0.02, 0.005]),
        np.array([-0.11, 0.002, 0.001]),
        (160, 120),
    )
    R1_deg = np.degrees(np.linalg.norm(so3_log(rig.T_rectleft_left[:3, :3])))
    assert R1_deg > 0.5  # a rotation the truth must not ignore
    n = 12
    times = [0.05 * k for k in range(n)]
    raw = [se3(so3_exp([0.0, 0.04 * k, 0.0]), [0.1 * k, 0.0, 0.03 * k]) for k in range(n)]
    img = cv2.resize(np.random.default_rng(0).integers(0, 255, (15, 20), dtype=np.uint8), (160, 120))
    with SequenceWriter(tmp_path / "raw", rig) as w:
        for t in times:
            w.add(t, img, img)
        (w.root / "groundtruth").mkdir()
        write_tum(w.root / "groundtruth" / "poses.tum", times, raw)
        (w.root / "groundtruth" / "transitions.csv").write_text("frame,from_area,to_area\n6,lab,corridor\n")
    out = write_euroc(open_sequence(tmp_path / "raw"), tmp_path / "euroc")
    (out / "areas.csv").write_text("frame,area\n0,lab\n6,corridor\n")
    # The rectified left camera from OpenCV directly: x_rect = R1 x_left, so T_world_rect = T_world_left [R1ᵀ | 0].
    R1, _, P1, _, _, _, _ = cv2.stereoRectify(
        rig.K_left, rig.dist_left, rig.K_right, rig.dist_right, rig.image_size, rig.R_right_left,
        rig.t_right_left_m.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=0,
    )  # fmt: skip
    rect = [T @ se3(R1.T, np.zeros(3)) for T in raw]
    truth = read_truth(out)
    assert truth.T_world_cam is not None and truth.transitions == [(6, "lab", "corridor")]
    assert np.allclose(truth.T_world_cam, np.stack(rect), atol=1e-9)
    # And by what the pose means: a world point seen through the truth pose and P1 lands where OpenCV's
    # rectification maps its raw-camera pixel.
    X = np.array([0.3, -0.2, 4.0, 1.0])
    for T_raw, T_truth in zip(raw, truth.T_world_cam, strict=True):
        x_raw = (se3_inverse(T_raw) @ X)[:3]
        uv_raw = (rig.K_left @ x_raw)[:2] / x_raw[2]
        uv_rect = cv2.undistortPoints(uv_raw.reshape(1, 1, 2), rig.K_left, rig.dist_left, R=R1, P=P1).ravel()
        x_truth = (se3_inverse(T_truth) @ X)[:3]
        assert np.allclose((P1[:, :3] @ x_truth)[:2] / x_truth[2], uv_rect, atol=1e-6)
    # The same in the project's layout (poses.tum of the raw left camera beside a raw rig.yaml).
    in_layout = read_truth(tmp_path / "raw").T_world_cam
    assert in_layout is not None and np.allclose(in_layout, np.stack(rect), atol=1e-9)
    # A run whose trajectory is exactly the rectified camera's (in its own world frame) scores zero errors.
    res = tmp_path / "results"
    res.mkdir()
    rows = ["frame,timestamp_s,new_area,local_map"] + [
        f"{k},{t:.9f},{int(k == 6)},{int(k >= 6)}" for k, t in enumerate(times)
    ]
    (res / "frames.csv").write_text("\n".join(rows) + "\n")
    write_tum(res / "trajectory.tum", times, [se3_inverse(rect[0]) @ T for T in rect])
    traj = evaluate_results(res, out, EvaluationConfig(rpe_delta_frames=2))["trajectory"]
    assert traj["ate_rmse_m"] < 1e-9
    assert traj["rpe_trans_rmse_m"] < 1e-9 and traj["rpe_rot_rmse_deg"] < 1e-6


def test_annotation_rows_in_any_order_and_duplicates(tmp_path: Path) -> None:
    from vision_submaps.evaluation.truth import _truth_from_annotation

    ann = tmp_path / "areas.csv"
    ann.write_text("frame,area\n41,corridor\n0,lab\n90,office\n")
    truth = _truth_from_annotation(ann, n_frames=100)
    assert truth.transitions == [(41, "lab", "corridor"), (90, "corridor", "office")]
    assert truth.frame_areas is not None
    assert list(truth.frame_areas[[0, 40, 41, 89, 90, 99]]) == [
        "lab",
        "lab",
        "corridor",
        "corridor",
        "office",
        "office",
    ]
    listed = tmp_path / "transitions.csv"
    listed.write_text("frame,from_area,to_area\n90,corridor,office\n41,lab,corridor\n")
    assert read_truth(listed).transitions == [(41, "lab", "corridor"), (90, "corridor", "office")]
    ann.write_text("frame,area\n0,lab\n41,corridor\n41,office\n")
    with pytest.raises(InputError, match=r"areas.csv: frame 41 is annotated twice"):
        read_truth(ann)


# ---------------------------------------------------------------------- truth against the run


def _write_sequence(root: Path, n: int, transitions: list[tuple[int, str, str]], dt_s: float = 0.05) -> Path:
    """A tiny rectified sequence in the project's layout: ``n`` frames, the camera 0.1 m further along z and
    1° further around y each frame, with poses, transitions and per-frame areas."""
    from vision_submaps.camera.rig import StereoRig
    from vision_submaps.core.formats import write_tum
    from vision_submaps.datasets.project import SequenceWriter

    img = np.zeros((120, 160), dtype=np.uint8)
    times = [dt_s * k for k in range(n)]
    with SequenceWriter(root, StereoRig.rectified(160, 120, 100.0, 0.1)) as w:
        for t in times:
            w.add(t, img, img)
        gt = w.root / "groundtruth"
        gt.mkdir()
        write_tum(gt / "poses.tum", times, [_pose(k) for k in range(n)])
        rows = "".join(f"{f},{a},{b}\n" for f, a, b in transitions)
        (gt / "transitions.csv").write_text("frame,from_area,to_area\n" + rows)
        areas = [transitions[0][1] if transitions else "lab"] + [b for _, _, b in transitions]
        starts = [0] + [f for f, _, _ in transitions]
        (gt / "areas.csv").write_text(
            "frame,area\n" + "".join(f"{f},{a}\n" for f, a in zip(starts, areas, strict=True))
        )
    return root


def _pose(k: float) -> np.ndarray:
    return se3(so3_exp([0.0, np.radians(1.0) * k, 0.0]), [0.02 * k, 0.0, 0.1 * k])


def _write_results(
    out: Path, n: int, splits: dict[int, int], run: dict[str, object] | None = None, dt_s: float = 0.05
) -> Path:
    """A results folder of ``n`` frames whose trajectory is the true one (world = first camera); ``splits``
    maps a frame to the local map that becomes active there; ``run`` is written as run.json."""
    import json

    from vision_submaps.core.formats import write_tum
    from vision_submaps.core.geometry import se3_inverse

    out.mkdir(parents=True)
    rows, active = ["frame,timestamp_s,new_area,event,local_map"], 0
    for f in range(n):
        active = splits.get(f, active)
        rows.append(f"{f},{dt_s * f:.9f},{int(f in splits)},{'split' if f in splits else 'no_cut'},{active}")
    (out / "frames.csv").write_text("\n".join(rows) + "\n")
    T0 = se3_inverse(_pose(0))
    write_tum(out / "trajectory.tum", [dt_s * f for f in range(n)], [T0 @ _pose(f) for f in range(n)])
    if run is not None:
        (out / "run.json").write_text(json.dumps(run))
    return out


def test_truth_of_another_sequence_is_refused(tmp_path: Path) -> None:
    """A run of one sequence scored against the truth of another gives an error, not scores."""
    from vision_submaps.evaluation.evaluate import evaluate_results

    short = _write_sequence(tmp_path / "short", 15, [])
    long = _write_sequence(tmp_path / "long", 40, [(25, "corridor", "office")])
    res = _write_results(
        tmp_path / "res", 15, {}, {"input": str(short), "state": "finished", "frames_total": 15}
    )
    with pytest.raises(InputError, match=r"long.*truth has 40 frames but the run's sequence .*short has 15"):
        evaluate_results(res, long)
    # Without run.json (nothing says the run stopped early) the frame counts must agree too.
    (res / "run.json").unlink()
    with pytest.raises(InputError, match="truth has 40 frames but the run processed 15 .*did not stop early"):
        evaluate_results(res, long)
    # Same number of frames at other times: the timestamps are checked where both have them.
    other_rate = _write_sequence(tmp_path / "other_rate", 15, [], dt_s=0.1)
    with pytest.raises(InputError, match="timestamps do not match the results: frame 1 is at 0.050000 s"):
        evaluate_results(res, other_rate)
    res2 = _write_results(tmp_path / "res2", 15, {}, {"input": str(other_rate), "state": "finished"}, 0.05)
    with pytest.raises(InputError, match="timestamps do not match the run's sequence"):
        evaluate_results(res2, _write_sequence(tmp_path / "s2", 15, []))
    # An annotation with a transition after the last frame of a run of its whole sequence is refused too.
    ann = tmp_path / "ann.csv"
    ann.write_text("frame,area\n0,lab\n500,hall\n")
    with pytest.raises(InputError, match="ann.csv: transition at frame 500 but the run's last frame is 14"):
        evaluate_results(res, ann, EvaluationConfig(tolerance_frames=5))


def test_run_stopped_early_is_scored_on_its_frames(tmp_path: Path) -> None:
    """--max-frames (fewer frames than the run's sequence) or an interrupted run: the truth is clipped to the
    processed frames, transitions after them are not missed, one warning; too few frames give no RPE."""
    from vision_submaps.evaluation.evaluate import evaluate_results

    seq = _write_sequence(tmp_path / "seq", 40, [(8, "lab", "hall"), (30, "hall", "office")])
    res = _write_results(tmp_path / "res", 10, {9: 1}, {"input": str(seq), "state": "finished"})
    rep = evaluate_results(res, seq)
    tr = rep["transitions"]
    assert tr["n_true"] == 1 and tr["missed"] == [] and tr["f1"] == pytest.approx(1.0)
    assert tr["per_transition"][0]["error_m"] == pytest.approx(0.1 * np.hypot(1.0, 0.2), rel=1e-6)
    assert rep["warnings"] == [
        "the run stopped early (10 of its sequence's 40 frames processed): scored on frames 0–9 of 40; "
        "1 true transition(s) after frame 9 not counted"
    ]
    traj = rep["trajectory"]
    assert traj["n_poses"] == 10 and traj["ate_rmse_m"] < 1e-9
    assert traj["rpe_note"] == "n/a: fewer than 11 frames" and np.isnan(traj["rpe_trans_rmse_m"])
    # An interrupted run whose sequence is no longer readable: its state says it stopped early.
    moved = _write_results(
        tmp_path / "moved", 20, {}, {"input": str(tmp_path / "gone"), "state": "interrupted"}
    )
    rep = evaluate_results(moved, seq, EvaluationConfig(rpe_delta_frames=5))
    assert rep["warnings"][0].startswith("the run stopped early (state interrupted in run.json)")
    assert rep["transitions"]["missed"] == [8] and rep["transitions"]["n_true"] == 1
    assert rep["trajectory"]["rpe_pairs"] == 15 and "rpe_note" not in rep["trajectory"]
    # A run of the whole sequence gets no warning.
    full = _write_results(tmp_path / "full", 40, {8: 1, 30: 2}, {"input": str(seq), "state": "finished"})
    rep = evaluate_results(full, seq)
    assert rep["warnings"] == [] and rep["transitions"]["f1"] == pytest.approx(1.0)


def test_pose_association_interpolates_between_poses() -> None:
    from vision_submaps.evaluation.trajectory import associate_poses

    t_pose = np.arange(20, dtype=np.float64) * 0.01
    T = np.stack([_pose(k) for k in range(20)])
    frames = np.array([-0.5, 0.0, 0.055, 0.1, 0.19, 0.23, 0.5])
    poses, valid = associate_poses(t_pose, T, frames, max_gap_s=0.05)
    assert valid.tolist() == [False, True, True, True, True, True, False]
    assert np.allclose(
        poses[2], _pose(5.5), atol=1e-12
    )  # midway: constant-rate motion is interpolated exactly
    assert np.allclose(poses[3], _pose(10), atol=1e-12)
    assert np.allclose(poses[5], _pose(19), atol=1e-12)  # after the last pose, within 50 ms: the nearest
    assert np.isnan(poses[0]).all() and np.isnan(poses[6]).all()


def test_partial_ground_truth_of_a_recording(tmp_path: Path) -> None:
    """Ground truth starting after the first images: trajectory on the covered frames, transitions on all of
    them (the travel before the ground truth from the estimated path), one warning; none covered: an error."""
    from vision_submaps.datasets import open_sequence, write_euroc
    from vision_submaps.evaluation.evaluate import evaluate_results

    seq = _write_sequence(tmp_path / "seq", 24, [(3, "lab", "hall")])
    euroc = write_euroc(open_sequence(seq), tmp_path / "euroc")
    gt_csv = euroc / "mav0" / "state_groundtruth_estimate0" / "data.csv"
    lines = gt_csv.read_text().splitlines()
    gt_csv.write_text("\n".join([lines[0], *lines[1 + 6 :]]) + "\n")  # no poses for frames 0-5
    res = _write_results(tmp_path / "res", 24, {4: 1}, {"input": str(euroc), "state": "finished"})
    rep = evaluate_results(res, euroc)
    assert rep["warnings"] == [
        "ground truth covers frames 6–23 (18 of 24): trajectory and landmarks scored on those, "
        "transitions on all frames"
    ]
    assert rep["trajectory"]["n_poses"] == 18 and rep["trajectory"]["ate_rmse_m"] < 1e-6
    tr = rep["transitions"]
    assert tr["f1"] == pytest.approx(1.0) and tr["tolerance"] == {"metres": 1.0}
    assert tr["per_transition"][0]["error_m"] == pytest.approx(0.1 * np.hypot(1.0, 0.2), rel=1e-4)
    gt_csv.write_text(lines[0] + "\n" + lines[-1].replace(lines[-1].split(",")[0], "9" * 19, 1) + "\n")
    with pytest.raises(InputError, match="no ground-truth pose within 50 ms of any frame"):
        evaluate_results(res, euroc)


def test_tolerance_error_names_the_truth_file(tmp_path: Path) -> None:
    from vision_submaps.evaluation.evaluate import evaluate_results

    res = _write_results(tmp_path / "res", 30, {12: 1})
    ann = tmp_path / "my_areas.csv"
    ann.write_text("frame,area\n0,lab\n10,hall\n")
    with pytest.raises(InputError) as err:
        evaluate_results(res, ann)
    assert str(err.value) == f"{ann}: no true poses to measure travel: give a tolerance in frames"
    # Nothing to match (no true transition): no tolerance needed, the split is a false split.
    ann.write_text("frame,area\n0,lab\n")
    tr = evaluate_results(res, ann)["transitions"]
    assert tr["false_splits"] == [12] and tr["f1"] == 0.0 and tr["tolerance"] is None


def test_partition_scores_need_two_classes_on_each_side() -> None:
    true_pos = np.array([[0, 0, 0], [0.1, 0, 0], [5, 0, 0], [5.1, 0, 0]], dtype=float)
    areas = np.array(["room", "room", "corridor", "corridor"])
    one_map = partition_scores(true_pos, np.zeros(4, dtype=np.int64), true_pos, areas, 0.3)
    assert one_map["ari"] is None and one_map["nmi"] is None
    assert one_map["note"] == "n/a: all 4 scored landmarks are in one local map"
    assert one_map["composition"] == [{"local_map": 0, "areas": {"corridor": 2, "room": 2}}]
    one_area = partition_scores(true_pos[:2], np.array([0, 1]), true_pos, areas, 0.3)
    assert one_area["ari"] is None and one_area["note"] == "n/a: all 2 scored landmarks are in one true area"


def test_cli_evaluate_summary_and_messages(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    import vision_submaps.cli.evaluate  # noqa: F401  (registers the evaluate command)
    from vision_submaps.cli import app

    monkeypatch.chdir(tmp_path)
    seq = _write_sequence(tmp_path / "seq", 30, [(12, "lab", "hall")])
    run: dict[str, object] = {
        "input": str(seq),
        "state": "finished",
        "config": {"method": "spectral", "areas": {"detector": "x"}},
    }
    a = _write_results(Path("a"), 30, {12: 1}, run)
    b = _write_results(Path("b"), 30, {5: 1, 14: 2}, {**run, "config": {"method": "fixed_size"}})
    runner = CliRunner()
    result = runner.invoke(app, ["evaluate", str(a), str(b), "--truth", str(seq)], terminal_width=200)
    assert result.exit_code == 0, result.output
    rows = [line.split() for line in result.output.splitlines() if line.split()[:1] in (["a"], ["b"])]
    assert [r[1:] for r in rows] == [
        ["x", "1.00", "0", "0", "0.00", "0.00"],
        ["fixed_size", "0.67", "1", "0", "0.20", "0.00"],
    ]
    assert "only meaningful across runs of the same trajectory" in result.output
    result = runner.invoke(
        app, ["evaluate", str(a), str(b), str(a), "--truth", str(seq), "--truth", str(seq)]
    )
    assert result.exit_code == 1
    assert result.output.strip() == (
        "error: give one --truth per results folder, or one for all (2 --truth for 3 results folders)"
    )
    # One folder: the transition table gives the dated entry and, in brackets, the frame of the decision.
    dated = _write_results(Path("dated"), 30, {14: 1}, run)
    (dated / "local_maps.json").write_text(
        '{"local_maps": [], "edges": [{"from": 0, "to": 1, "frame": 14, "kind": "new", "entered_frame": 12}]}'
    )
    result = runner.invoke(app, ["evaluate", str(dated), "--truth", str(seq)], terminal_width=200)
    assert result.exit_code == 0, result.output
    row = next(line for line in result.output.splitlines() if "lab → hall" in line)
    assert row.replace("│", " ").split() == ["12", "lab", "→", "hall", "12", "(14)", "0", "+0.00"]
    short = _write_results(tmp_path / "short", 8, {}, {"input": str(seq), "state": "finished"})
    result = runner.invoke(app, ["evaluate", str(short), "--truth", str(seq)], terminal_width=200)
    assert result.exit_code == 0, result.output
    assert "warning:" in result.output and "n/a: fewer than 11 frames" in result.output
