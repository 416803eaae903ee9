"""`deploy --conditions`: the pose set under fixed scene changes, success per condition; condition files read
with one line per bad value; without conditions a deployment is what it was."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from demotape.lab import DeployConfig, LabError, deploy, view
from demotape.lab.conditions import builtin_file, load_conditions, read_conditions
from demotape.recorder.ros2 import deserialize
from demotape.robot import load_task, scene_from_dict
from tests._rrd import components
from tests._rrd import verify as verify_rrd

POSES = """
[[pose]]
name = "near"
offset = [0.03, 0.0, 0.0]
tilt = [0, 3]
"""

CONDITIONS = (Path(__file__).parent.parent / "data" / "conditions" / "dim_and_busy.toml").read_text()


def test_the_cup_conditions_have_a_default_and_a_held_out_set_of_the_same_kinds_with_other_values() -> None:
    for name in ("cup", "cup-varied"):
        task = load_task(name)
        path = builtin_file(task)
        assert path is not None and path.name == "cup.toml"
        sets = read_conditions(path, task)
        assert set(sets) == {"default", "holdout"}
        default, holdout = ({c.name: c for c in sets[k]} for k in ("default", "holdout"))
        assert list(default) == list(holdout)
        assert {"dim", "bright", "light-moved", "table", "target-colour", "distractors", "camera", "busy-lab"} == set(
            default
        )
        assert all(default[k].scene != holdout[k].scene for k in default)
    dim = load_conditions("dim", load_task("cup"))
    assert [c.name for c in dim] == ["dim"] and dim[0].scene.light.scale == 0.4
    with pytest.raises(LabError, match="sets default, holdout; conditions bright"):
        load_conditions("foggy", load_task("cup"))
    with pytest.raises(LabError, match="no built-in conditions for task 'mug'"):
        load_conditions("default", load_task("mug"))


def test_a_bad_condition_file_is_one_line_per_bad_value(tmp_path: Path) -> None:
    bad = CONDITIONS.replace("scale = 0.4", "scale = 4.0").replace("rgb = [0.1, 0.7, 0.2]", "rgb = [0.1, 0.7]")
    bad = bad.replace("camera = { noise_sigma = 0.02, jpeg_quality = 50 }", "camera = { noise = 0.02 }")
    path = tmp_path / "c.toml"
    path.write_text(bad)
    with pytest.raises(LabError) as err:
        load_conditions(str(path), load_task("cup"))
    lines = str(err.value).splitlines()
    assert len(lines) == 3, lines
    assert lines[0] == f"{path}: default[0].light.scale = 4.0: must be a number in [0.05, 1.6]"
    assert lines[1] == f"{path}: default[1].distractors[0].rgb = [0.1, 0.7]: must be 3 numbers in [0, 1]"
    assert lines[2].startswith(f"{path}: unknown key default[1].camera.noise; valid keys: blur_sigma_px")
    path.write_text(CONDITIONS.replace("offset = [0.15, 0.05]", "offset = [0.02, 0.0]"))
    with pytest.raises(LabError) as err:
        load_conditions(str(path), load_task("cup"))
    (line,) = str(err.value).splitlines()
    assert line.startswith(f"{path}: default[1].distractors[0].offset = [0.02, 0.0]: must stand on the table")


def test_deploy_runs_the_poses_under_each_condition_and_reports_each(policy_path: Path, tmp_path: Path) -> None:
    (tmp_path / "poses.toml").write_text(POSES)
    (tmp_path / "c.toml").write_text(CONDITIONS)
    config = DeployConfig(
        policy_path,
        tmp_path / "out",
        trials=2,
        poses=tmp_path / "poses.toml",
        timeout_s=0.5,
        camera_size=64,
        conditions=str(tmp_path / "c.toml"),
    )
    report = deploy(config)
    assert report["overall"]["trials"] == 4 and report["config"]["conditions"] == str(tmp_path / "c.toml")
    assert [(c["condition"], c["trials"]) for c in report["conditions"]] == [("dim", 2), ("busy", 2)]
    assert [t["condition"] for t in report["trials"]] == ["dim", "dim", "busy", "busy"]
    markdown = (tmp_path / "out" / "report.md").read_text()
    assert "| dim | the lights at 40% |" in markdown and "| all | every condition |" in markdown
    starts = {}
    for trial in report["trials"]:
        with open(trial["path"], "rb") as f:
            reader = make_reader(f)
            meta = next(r.metadata for r in reader.iter_metadata() if r.name == "demotape.session")
            (scene,) = [deserialize(m.data, s.name).data for s, _, m in reader.iter_messages(topics=["/scene"])]
            first = next(m.data for _, _, m in reader.iter_messages(topics=["/robot/ee_pose"]))
        assert json.loads(meta["condition"])["name"] == trial["condition"]
        shown = scene_from_dict(json.loads(scene))
        assert (shown.light.scale == 0.4) == (trial["condition"] == "dim")
        assert len(shown.distractors) == (trial["condition"] == "busy")
        starts.setdefault(trial["trial"], set()).add(bytes(first[12:]))  # past the header's stamp
    assert all(len(s) == 1 for s in starts.values())  # a trial starts where it does under every condition

    # Its view shows the camera's first frame under each condition, as recorded, in a view named by it.
    out = view(tmp_path / "out", save=tmp_path / "view.rrd")
    assert out is not None
    verify_rrd(out)
    for c in report["conditions"]:
        (trial, *_) = [t for t in report["trials"] if t["condition"] == c["condition"]]
        with open(trial["path"], "rb") as f:
            (_, _, m), *_ = make_reader(f).iter_messages(topics=["/camera/image/compressed"])
        blob = components(out, f"/deploy/conditions/{c['condition']}")["EncodedImage:blob"]
        assert bytes(blob[0][0]) == bytes(deserialize(m.data, "sensor_msgs/msg/CompressedImage").data)
    (bp,) = RrdReader(out).blueprints()
    names = set()
    for chunk in RrdReader(out).stream(store=bp).to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            names |= {v for row in batch.column("ViewBlueprint:display_name").to_pylist() for v in (row or [])}
    assert {"dim: the lights at 40%"} <= names


def test_deploy_without_conditions_reports_and_records_what_it_did_before(policy_path: Path, tmp_path: Path) -> None:
    (tmp_path / "poses.toml").write_text(POSES)
    config = DeployConfig(
        policy_path, tmp_path / "out", trials=1, poses=tmp_path / "poses.toml", timeout_s=0.5, camera_size=64
    )
    report = deploy(config)
    assert "conditions" not in report and "conditions" not in report["config"]
    assert "condition" not in report["trials"][0] and not (tmp_path / "out" / "report.md").exists()
    with open(report["trials"][0]["path"], "rb") as f:
        reader = make_reader(f)
        assert "/scene" not in {c.topic for c in reader.get_summary().channels.values()}
        meta = next(r.metadata for r in reader.iter_metadata() if r.name == "demotape.session")
    assert "condition" not in meta and "conditions" not in json.loads(meta["deploy_config"])


def test_the_screenshot_helper_renders_every_condition_and_the_docs_show_them_all(tmp_path: Path) -> None:
    import subprocess
    import sys

    import cv2
    import numpy as np

    root = Path(__file__).resolve().parents[2]
    tool = root / "tools" / "condition_screenshots.py"
    done = subprocess.run(
        [sys.executable, str(tool), "--size", "48", "--out", str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    task = load_task("cup")
    sets = read_conditions(builtin_file(task), task)  # type: ignore[arg-type]
    names = ["none"] + [f"{s}-{c.name}" for s, cs in sets.items() for c in cs]
    assert sorted(p.stem for p in tmp_path.glob("*.png")) == sorted(names)
    none = cv2.imread(str(tmp_path / "none.png")).astype(float)
    for name in names[1:]:
        assert np.abs(cv2.imread(str(tmp_path / f"{name}.png")).astype(float) - none).mean() > 1.0, name
    assert {p.stem for p in (root / "docs" / "images" / "conditions").glob("*.png")} == set(names)


def test_deploy_conditions_on_the_command_line_prints_and_writes_success_per_condition(
    policy_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from demotape.cli import main

    (tmp_path / "poses.toml").write_text(POSES)
    args = ["deploy", str(policy_path), "--out", str(tmp_path / "out"), "--poses", str(tmp_path / "poses.toml")]
    assert main([*args, "--trials", "1", "--timeout", "0.3", "--task", "cup", "--conditions", "dim"]) == 0
    assert "per condition" in capsys.readouterr().out
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert [c["condition"] for c in report["conditions"]] == ["dim"]
    assert main([*args, "--trials", "1", "--conditions", "foggy", "--force"]) == 2
    assert "no condition set or condition 'foggy'" in capsys.readouterr().err
