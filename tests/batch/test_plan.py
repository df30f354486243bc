"""Batch plans: sequences × configurations from YAML, every mistake one message naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from vision_submaps.batch.plan import config_id, load_plan
from vision_submaps.batch.sources import SCENARIOS, is_url, local_copy, scenario_folder, worldgen_sequence
from vision_submaps.core.config import apply_overrides, from_dict
from vision_submaps.core.errors import ConfigError, InputError, SequenceError
from vision_submaps.run.pipeline import PipelineConfig

REPO = Path(__file__).resolve().parents[2]


def _plan(tmp_path: Path, data: object) -> Path:
    path = tmp_path / "plan.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_grid_gives_every_combination_with_stable_ids(tmp_path: Path) -> None:
    (tmp_path / "seqA").mkdir()
    plan = load_plan(
        _plan(
            tmp_path,
            {
                "sequences": ["seqA", {"world": "ring", "trajectory": "loop", "frames": 6, "stride": 40}],
                "detectors": ["default", "paper"],
                "set": ["run.checkpoint_every=0"],
                "grid": {"areas.ncut_max": [0.2, 0.25], "areas.persist_runs": [8]},
                "max_frames": 5,
            },
        )
    )
    assert [s.name for s in plan.sequences] == ["seqA", "ring-loop"]
    assert plan.sequences[0].location == str((tmp_path / "seqA").resolve())
    assert plan.sequences[1].render == {"frames": 6, "stride": 40}
    assert len(plan.configs) == 4 and plan.max_frames == 5
    first = plan.configs[0]
    assert first.overrides == (
        "areas.detector=default",
        "run.checkpoint_every=0",
        "areas.ncut_max=0.2",
        "areas.persist_runs=8",
    )
    cfg = from_dict(PipelineConfig, apply_overrides({}, list(first.overrides)))
    assert cfg.areas.ncut_max == 0.2 and cfg.areas.persist_runs == 8 and cfg.run.checkpoint_every == 0
    assert first.config_id == f"default-{config_id(cfg)}" and len(config_id(cfg)) == 8
    assert [c.detector for c in plan.configs] == ["default", "default", "paper", "paper"]
    # The id is the hash of the whole configuration: the same settings written otherwise give the same id.
    same = from_dict(PipelineConfig, apply_overrides({}, ["areas.persist_runs=8", "areas.ncut_max=0.20"]))
    assert config_id(same) != config_id(cfg)  # checkpoint_every differs
    same = from_dict(
        PipelineConfig,
        apply_overrides({}, ["run.checkpoint_every=0", "areas.persist_runs=8", "areas.ncut_max=0.20"]),
    )
    assert config_id(same) == config_id(cfg)


def test_settings_list_and_defaults(tmp_path: Path) -> None:
    (tmp_path / "s").mkdir()
    plan = load_plan(
        _plan(
            tmp_path,
            {"sequences": [{"path": "s", "name": "mine"}], "settings": [[], {"areas.ncut_max": 0.35}]},
        )
    )
    assert [c.overrides for c in plan.configs] == [
        ("areas.detector=default",),
        ("areas.detector=default", "areas.ncut_max=0.35"),
    ]
    assert plan.configs[0].config_id == f"default-{config_id(PipelineConfig())}"
    (task,) = plan.tasks()[:1]
    assert task.sequence == "mine" and task.truth == task.source == str((tmp_path / "s").resolve())
    assert task.key == f"mine/{plan.configs[0].config_id}"
    assert task.pipeline_config() == PipelineConfig()


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"sequences": ["nowhere"]}, r"sequences\[0\]: .*nowhere does not exist"),
        ({"sequences": ["s"], "detector": ["paper"]}, "unknown key 'detector'"),
        ({"sequences": [{"path": "s", "seed": 1}]}, r"sequences\[0\]: unknown key 'seed'"),
        ({"sequences": [{"path": "s", "world": "ring"}]}, "exactly one of path, world or worldgen"),
        ({"sequences": [{"worldgen": "V9"}]}, "unknown worldgen scenario 'V9'"),
        ({"sequences": [{"world": "nope"}]}, r"sequences\[0\]: unknown world 'nope'"),
        ({"sequences": [{"world": "ring", "trajectory": "nope"}]}, r"sequences\[0\]: .*nope"),
        ({"sequences": ["s", "s"]}, "two sequences named 's'"),
        ({"sequences": ["s"], "detectors": ["nope"]}, "unknown detector 'nope'"),
        ({"sequences": ["s"], "grid": {"areas.ncut_max": [0.2, 0.2]}}, "two configurations named"),
        ({"sequences": ["s"], "grid": {"a": [1]}, "settings": [[]]}, "either 'grid' or 'settings'"),
        ({"sequences": ["s"], "grid": {"areas.ncut_max": 0.2}}, "non-empty list of values"),
        ({"sequences": ["s"], "set": ["areas.ncut_max"]}, "KEY=VALUE"),
        ({"sequences": ["s"], "max_frames": 0}, "max_frames must be a positive integer"),
        ({"sequences": []}, "'sequences' must be a non-empty list"),
        ([1, 2], "a plan must be a mapping"),
    ],
)
def test_plan_mistakes_name_the_file(tmp_path: Path, data: object, message: str) -> None:
    (tmp_path / "s").mkdir()
    path = _plan(tmp_path, data)
    with pytest.raises(InputError, match=message) as info:
        load_plan(path)
    assert str(info.value).startswith(str(path))


def test_bad_settings_and_files(tmp_path: Path) -> None:
    (tmp_path / "s").mkdir()
    path = _plan(tmp_path, {"sequences": ["s"], "set": ["areas.nope=1"]})
    with pytest.raises(ConfigError, match=f"{path}: unknown configuration key 'areas.nope'"):
        load_plan(path)
    with pytest.raises(InputError, match="plan file not found"):
        load_plan(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("sequences: [a\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_plan(bad)


def test_shipped_example_plans_load() -> None:
    plans = sorted((REPO / "examples").glob("*.yaml"))
    assert {p.name for p in plans} >= {"validation_plan.yaml", "euroc_micro_plan.yaml"}
    validation = load_plan(REPO / "examples" / "validation_plan.yaml")
    kinds = {s.kind for s in validation.sequences}
    assert kinds == {"world", "worldgen"}
    assert {s.location for s in validation.sequences if s.kind == "worldgen"} == set(SCENARIOS)


def test_worldgen_folders_and_urls(tmp_path: Path) -> None:
    assert scenario_folder("V4", tmp_path) == tmp_path / "V4_three_rooms"
    (tmp_path / "V4").mkdir()
    assert scenario_folder("V4", tmp_path) == tmp_path / "V4"  # a render under its bare key
    assert is_url("s3://bucket/seq") and is_url("file:///data/seq")
    assert not is_url("/data/seq") and not is_url("C://data") and not is_url("relative/seq")


def test_a_sequence_from_a_url_is_copied_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("VISION_SUBMAPS_CACHE", str(tmp_path / "cache"))
    src = tmp_path / "remote" / "seq"
    (src / "mav0" / "cam0").mkdir(parents=True)
    (src / "mav0" / "cam0" / "data.csv").write_text("#timestamp,filename\n1,1.png\n")
    (src / "areas.csv").write_text("frame,area\n")
    truth = local_copy(f"file://{src}/areas.csv")  # a file keeps being a file
    assert (
        truth.is_file()
        and truth.read_text() == "frame,area\n"
        and truth.parent == tmp_path / "cache" / "fetched"
    )
    copy = local_copy(f"file://{src}")
    assert copy.parent == tmp_path / "cache" / "fetched" and copy.name.startswith("seq-")
    assert (copy / "mav0" / "cam0" / "data.csv").read_text() == "#timestamp,filename\n1,1.png\n"
    assert (copy / "areas.csv").is_file()
    (src / "areas.csv").unlink()
    assert local_copy(f"file://{src}") == copy  # reused, not fetched again
    assert local_copy(str(src)) == src
    plan = _plan(tmp_path, {"sequences": [f"file://{tmp_path}/remote/missing"]})
    with pytest.raises(InputError, match="does not exist"):
        load_plan(plan)
    with pytest.raises(SequenceError, match="no such file or folder"):
        local_copy(f"file://{tmp_path}/remote/missing")


def test_a_failed_worldgen_render_names_the_scenario(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fake = tmp_path / "worldgen"
    fake.mkdir()
    (fake / "render_world.py").write_text("import sys\nsys.exit(3)\n")
    monkeypatch.setenv("VISION_SUBMAPS_WORLDGEN", str(fake))
    with pytest.raises(InputError, match=r"V4_three_rooms: worldgen's render of V4 failed \(exit code 3"):
        worldgen_sequence("V4", tmp_path / "worlds")
    monkeypatch.setenv("VISION_SUBMAPS_WORLDGEN", str(tmp_path / "nowhere"))
    with pytest.raises(InputError, match="worldgen not found"):
        worldgen_sequence("V4", tmp_path / "worlds")
