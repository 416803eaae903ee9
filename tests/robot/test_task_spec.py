"""Task specs: a bad value is one line naming the file, the key and what is valid, also through `demotape tasks
check`; good specs load, keep their digest through the stored layout, and docs/tasks.md's example validates."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from demotape.cli import main
from demotape.robot.task.load import TaskError, builtin_names, builtin_text, load_task, task_from_dict

ROOT = Path(__file__).resolve().parents[2]
CUP = builtin_text("cup")
MUG = builtin_text("mug")
SHELF = builtin_text("shelf")
CUP_DIGEST = "9906893d5d60"  # the paper's task as recorded before tasks were data: it must not change
SPHERE = "[[safety.sphere]]\ncenter = [0.0, 0.0, 0.1625]\nradius = 0.8\n"


def _with(old: str, new: str) -> str:
    """cup.toml with its first `old` replaced by `new`."""
    assert old in CUP, old
    return CUP.replace(old, new, 1)


# (the spec's text, what the line must name, what it must say is valid)
BAD = [
    pytest.param(
        _with('name = "cup"\ndescription', 'name = "cup"\ncolour = "red"\ndescription'),
        "unknown key colour",
        "valid keys: camera, description, format_version, goal",
        id="unknown-top-level-key",
    ),
    pytest.param(
        _with("hold_s = 0.4", "hold_s = 0.4\nspeed = 1"), "goal.speed", "valid keys: hold_s", id="unknown-goal-key"
    ),
    pytest.param(
        _with("position = [0.45, 0.0]", "position = [0.45, 0.0]\nweight = 0.2"),
        "unknown key scene.object[0].weight",
        "valid keys: fixed, friction, mass, mjcf, mjcf_text, movable, name, part",
        id="unknown-object-key",
    ),
    pytest.param(
        _with("offset = [0.06, 0.0, 0.03]", "offset = [0.06, 0.0, 0.03]\nspeed = 2"),
        "unknown key poses.default[0].speed",
        "valid keys: cup_xy, name, offset, tilt, yaw",
        id="unknown-pose-key",
    ),
    pytest.param(
        _with("format_version = 1", "format_version = 2"), "format_version = 2", "must be 1", id="format-version"
    ),
    pytest.param(
        _with('name = "cup"\ndescription', "description"),
        "name: is required",
        "lowercase letters, digits, - or _ (1-64)",
        id="missing-name",
    ),
    pytest.param(
        _with('name = "cup"\ndescription', 'name = "My Cup"\ndescription'),
        "name = 'My Cup'",
        "must be lowercase letters, digits, - or _ (1-64)",
        id="bad-name-characters",
    ),
    pytest.param(
        _with('shape = "cylinder"', 'shape = "cone"'),
        "scene.object[0].shape = 'cone'",
        "must be one of box, cylinder, sphere",
        id="unknown-shape",
    ),
    pytest.param(
        _with("size = [0.04, 0.10]", "size = [0.04, 0.10, 0.2]"),
        "scene.object[0].size = [0.04, 0.1, 0.2]",
        "must be 2 numbers in [0.002, 1] m (cylinder: radius, height)",
        id="wrong-size-count",
    ),
    pytest.param(
        _with("size = [0.04, 0.10]", "size = [-0.04, 0.10]"),
        "scene.object[0].size = [-0.04, 0.1]",
        "must be 2 numbers in [0.002, 1] m",
        id="negative-size",
    ),
    pytest.param(
        _with("rgba = [0.85, 0.12, 0.10, 1.0]", "rgba = [1.5, 0.12, 0.10, 1.0]"),
        "scene.object[0].rgba = [1.5, 0.12, 0.1, 1.0]",
        "must be 4 numbers in [0, 1]",
        id="rgba-out-of-range",
    ),
    pytest.param(
        _with("position = [0.45, 0.0]", "position = [0.45, 1.5]"),
        "scene.object[0].position = [0.45, 1.5]",
        "must be [x, y] on the table: x in [-0.7, 1.3] m, y in [-1, 1] m",
        id="position-off-the-table",
    ),
    pytest.param(
        _with('target = "cup"', 'target = "mug"'),
        "goal.target = 'mug'",
        "must name a scene object: cup",
        id="target-not-in-scene",
    ),
    pytest.param(
        _with(
            "[goal]", '[[scene.object]]\nname = "cup"\nshape = "sphere"\nsize = [0.03]\nposition = [0.3, 0.3]\n\n[goal]'
        ),
        "scene.object[1].name = 'cup'",
        "must be unique in the scene; scene.object[0] has it",
        id="duplicate-object-names",
    ),
    pytest.param(
        _with('name = "cup"\nshape', 'name = "flange"\nshape').replace('target = "cup"', 'target = "flange"'),
        "scene.object[0].name = 'flange'",
        "must not be the name of one of the arm's bodies",
        id="object-named-like-an-arm-body",
    ),
    pytest.param(
        _with('name = "inside"', 'name = "body"'),
        "scene.object[0].part[0].name = 'body'",
        "must be unique in the object",
        id="part-named-body",
    ),
    pytest.param(
        _with("view = [0.0, 0.0, -1.0]", "view = [0.0, 0.0, 0.0]"),
        "goal.view = [0.0, 0.0, 0.0]",
        "must be a non-zero direction",
        id="view-zero",
    ),
    pytest.param(
        _with("standoff_m = 0.25", "standoff_m = 0.40"),
        "goal.standoff_m = 0.4",
        "must lie in [min_standoff_m, max_standoff_m] = [0.15, 0.35] m",
        id="standoff-outside-min-max",
    ),
    pytest.param(
        _with("min_standoff_m = 0.15", "min_standoff_m = 0.5"),
        "goal.min_standoff_m = 0.5",
        "must be at most goal.max_standoff_m = 0.35 m",
        id="min-standoff-above-max",
    ),
    pytest.param(
        _with("max_tilt_deg = 10.0", "max_tilt_deg = 75.0"),
        "goal.max_tilt_deg = 75.0",
        "must be a number in (0, 60] deg",
        id="max-tilt-out-of-range",
    ),
    pytest.param(
        _with("hold_s = 0.4", "yaw_axis = [0.0, 0.0, 1.0]\nhold_s = 0.4"),
        "goal.yaw_axis = [0.0, 0.0, 1.0]",
        "must be a direction across goal.view",
        id="yaw-axis-along-the-view",
    ),
    pytest.param(
        _with("hold_s = 0.4", "hold_s = -1"), "goal.hold_s = -1", "must be a number in [0, 10] s", id="hold-negative"
    ),
    pytest.param(
        _with("time_limit_s = 60.0", "time_limit_s = 0"),
        "goal.time_limit_s = 0",
        "must be a number in [1, 600] s",
        id="time-limit-zero",
    ),
    pytest.param(
        CUP[: CUP.index("[goal]")] + CUP[CUP.index("[start]") :],
        "goal: is required",
        "must be a table ([goal]",
        id="goal-missing",
    ),
    pytest.param(
        _with("x = [0.35, 0.58]", "x = [0.58, 0.35]"),
        "scene.object[0].movable.x = [0.58, 0.35]",
        "must be [low, high] with low <= high",
        id="movable-range-low-above-high",
    ),
    pytest.param(
        _with("move_probability = 0.5", "move_probability = 1.5"),
        "start.move_probability = 1.5",
        "must be a number in [0, 1]",
        id="move-probability",
    ),
    pytest.param(
        _with("move_probability = 0.5", 'move_probability = 0.5\nlateral_spread = "uniform"'),
        "start.lateral_spread = 'uniform'",
        'must be "distance" (evenly over the distance) or "area"',
        id="lateral-spread",
    ),
    pytest.param(
        _with("move_probability = 0.5", "move_probability = 0.5\ntilt_jitter_deg = 25"),
        "start.tilt_jitter_deg = 25",
        "must be a number in [0, 20] deg",
        id="tilt-jitter",
    ),
    pytest.param(
        _with("standoff_m = 0.25 ", "standoff_m = 0.9 ").replace("max_standoff_m = 0.35", "max_standoff_m = 0.95"),
        "scene.object[0].position = [0.45, 0]",
        "it must be within the arm's reach, 0.85 m",
        id="goal-out-of-reach",
    ),
    pytest.param(
        _with("position = [0.45, 0.0]", "position = [0.62, 0.0]"),
        "scene.object[0].position = [0.62, 0.0]",
        "must lie in movable.x = [0.35, 0.58] m",
        id="position-outside-its-movable-range",
    ),
    pytest.param(
        _with("x = [0.35, 0.58]", "x = [0.35, 1.2]"),
        "scene.object[0].movable = {'x': [0.35, 1.2], 'y': [-0.2, 0.2]}",
        "it must be within the arm's reach, 0.85 m",
        id="movable-range-out-of-reach",
    ),
    pytest.param(
        CUP + "\n[safety]\n[[safety.sphere]]\ncenter = [0.0, 0.0, 0.1625]\nradius = 0.3\n",
        "scene.object[0].position = [0.45, 0]",
        "outside the safety workspace ([safety], or the default workspace without one): outside safety.sphere[0]",
        id="goal-outside-the-workspace",
    ),
    pytest.param(
        _with("view = [0.0, 0.0, -1.0]", "view = [1.0, 0.0, 0.0]") + "\n[safety]\n" + SPHERE + "[safety.tilt]\n",
        "goal.view = [1.0, 0.0, 0.0]",
        "it must be within safety.tilt.max_deg = 45 deg",
        id="view-outside-the-tilt-limit",
    ),
    pytest.param(
        _with("standoff_m = [0.12, 0.45]", "standoff_m = [0.9, 1.0]"),
        "start.standoff_m = [0.9, 1.0]",
        "at least 5% must",
        id="starts-outside-the-workspace",
    ),
    pytest.param(
        _with("offset = [0.06, 0.0, 0.03]", "offset = [0.5, 0.5, 0.5]"),
        "poses.default[0].offset = [0.5, 0.5, 0.5]",
        "it must be within the arm's reach, 0.85 m",
        id="pose-beyond-reach",
    ),
    pytest.param(
        CUP.replace("[[poses.default]]", "[[poses.other]]"),
        "poses.default: is required",
        "a list of [[poses.default]] tables",
        id="poses-default-missing",
    ),
    pytest.param(
        _with('name = "close-2"', 'name = "close-1"'),
        "poses.default[1].name = 'close-1'",
        "must be unique in poses.default; poses.default[0] has it",
        id="duplicate-pose-names",
    ),
    pytest.param(
        CUP + "\n[safety]\n[[safety.sphere]]\ncenter = [0.0, 0.0, 0.1625]\nradius = -0.8\n",
        "safety.sphere[0].radius = -0.8",
        "must be a number in (0, 3] m",
        id="bad-safety-volume",
    ),
    pytest.param(
        CUP + '\n[safety]\ncombine = "xor"\n' + SPHERE,
        "safety.combine = 'xor'",
        "must be one of intersection, union",
        id="bad-safety-combine",
    ),
    pytest.param(
        CUP + "\n[safety]\n" + SPHERE + "[safety.tilt]\nmax_deg = 180.0\n",
        "safety.tilt.max_deg = 180.0",
        "must be a number in (0, 180) deg",
        id="bad-safety-tilt",
    ),
    pytest.param(
        _with("position = [0.45, 0.0]", 'position = [0.45, 0.0]\nmjcf = "handle.xml"'),
        "scene.object[0].mjcf = 'handle.xml'",
        "must be an MJCF fragment file, relative to the spec's folder",
        id="mjcf-file-missing",
    ),
    pytest.param(
        _with("hold_s = 0.4", "mirror = true\nhold_s = 0.4"),
        "goal.mirror = True",
        "needs goal.yaw_axis, or goal.mirror_axis where yaw is free (the mirror plane is spanned by goal.view "
        "and that axis)",
        id="mirror-without-an-axis",
    ),
    pytest.param(
        MUG.replace("mirror = true", "mirror = true\nmirror_axis = [1.0, 0.0, 0.0]", 1),
        "goal.mirror_axis = [1.0, 0.0, 0.0]",
        "is for a goal where yaw is free; with goal.yaw_axis the mirror plane is spanned by goal.view and it",
        id="mirror-axis-beside-a-yaw-axis",
    ),
    pytest.param(
        SHELF.replace("mirror_axis = [0.0, 0.0, 1.0]", "mirror_axis = [1.0, 0.0, 0.0]", 1),
        "goal.mirror_axis = [1.0, 0.0, 0.0]",
        "must be a direction across goal.view, not zero or along the view",
        id="mirror-axis-along-the-view",
    ),
    pytest.param(
        SHELF.replace("center = [-0.0815, 0.0, 0.22]", "center = [-0.0815, 0.01, 0.22]", 1),
        "goal.mirror = true: the target 'crate' is not symmetric across its mirror plane (through goal.point, "
        "normal [0, -1, 0] in the target's frame)",
        "its box 'marker-centre' has no mirror image (its centre mirrors to [-0.0815, -0.01, 0.22] m)",
        id="mirror-on-an-asymmetric-yaw-free-target",
    ),
    pytest.param(
        MUG.replace("center = [0.055, 0.0, 0.05]", "center = [0.055, 0.01, 0.05]", 1),
        "goal.mirror = true: the target 'mug' is not symmetric across its mirror plane (through goal.point, normal "
        "[0, -1, 0] in the target's frame)",
        "its box 'handle' has no mirror image (its centre mirrors to [0.055, -0.01, 0.05] m)",
        id="mirror-on-an-asymmetric-target",
    ),
    pytest.param(
        CUP + '\nbroken = "unterminated\n',
        "not valid TOML",
        f"(at line {CUP.count(chr(10)) + 2}, column 23)",  # the line after cup.toml's last
        id="malformed-toml",
    ),
]


@pytest.mark.parametrize(("text", "key", "rule"), BAD)
def test_a_bad_value_is_one_line_naming_the_file_the_key_and_what_is_valid(
    text: str, key: str, rule: str, tmp_path: Path
) -> None:
    path = tmp_path / "spec.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as caught:
        load_task(path)
    (line,) = caught.value.lines
    assert line.startswith(f"{path}: "), line
    assert key in line and rule in line, line


@pytest.mark.parametrize(("text", "key", "rule"), BAD)
def test_tasks_check_prints_that_line_and_fails(
    text: str, key: str, rule: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "spec.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as caught:
        load_task(path)
    assert main(["tasks", "check", str(path)]) == 1
    out, err = capsys.readouterr()
    assert out == "" and err.splitlines() == caught.value.lines
    assert key in err and "Traceback" not in err


def test_every_bad_value_is_its_own_line(tmp_path: Path) -> None:
    path = tmp_path / "spec.toml"
    path.write_text(CUP.replace("[goal]", "[goalx]", 1).replace("tilt_deg = 30.0", "tilt_deg = 90.0"))
    with pytest.raises(TaskError) as caught:
        load_task(path)
    assert [line.split(": ", 2)[1] for line in caught.value.lines] == [
        "unknown key goalx; valid keys",
        "goal",
        "start.tilt_deg = 90.0",
    ]


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_loads_and_keeps_its_digest_through_the_stored_layout(name: str) -> None:
    task = load_task(name)
    assert task.name == name and task.source == f"builtin:{name}" and "default" in task.poses
    again = task_from_dict(task.to_dict())
    assert again.digest() == task.digest() and again == task


@pytest.mark.parametrize(
    ("view", "yaw_axis"),
    [("[0.342, 0.0, -0.940]", "[0.0, 1.0, 0.0]"), ("[0.3, -0.2, -0.9]", "[1.0, 1.0, 0.0]"), ("[0.5, 0.5, -1]", None)],
)
def test_a_stored_copy_keeps_the_digest_of_a_view_not_along_an_axis(view: str, yaw_axis: str | None) -> None:
    """The goal normalises view and yaw_axis; normalising the stored, normalised copy again must change nothing."""
    text = _with("view = [0.0, 0.0, -1.0]", f"view = {view}")
    if yaw_axis:
        text = text.replace("hold_s = 0.4", f"yaw_axis = {yaw_axis}\nhold_s = 0.4")
    from demotape.robot.task._check import parse_task

    task = parse_task(text, "tilted.toml", None)
    again = task_from_dict(task.to_dict())
    assert again.goal == task.goal and again.digest() == task.digest()
    assert task_from_dict(again.to_dict()).digest() == task.digest()


def test_the_cup_task_is_the_paper_s_task_unchanged() -> None:
    assert "cup" in builtin_names()
    assert load_task("cup").digest() == CUP_DIGEST
    assert load_task() == load_task("cup")


def test_the_same_spec_from_a_file_is_the_same_task(tmp_path: Path) -> None:
    path = tmp_path / "my-cup.toml"
    path.write_text(CUP)
    task = load_task(path)
    assert task.source == str(path) and task.digest() == CUP_DIGEST


def test_an_mjcf_fragment_file_is_read_relative_to_the_spec_and_stored_with_the_task(tmp_path: Path) -> None:
    (tmp_path / "parts").mkdir()
    handle = '<geom name="cup_handle" type="capsule" fromto="0.045 0 0.03 0.045 0 0.08" size="0.008"/>\n'
    (tmp_path / "parts" / "handle.xml").write_text(handle)
    spec = tmp_path / "specs" / "mug.toml"
    spec.parent.mkdir()
    spec.write_text(_with("position = [0.45, 0.0]", 'position = [0.45, 0.0]\nmjcf = "../parts/handle.xml"'))
    task = load_task(spec)
    assert task.target.mjcf == handle
    stored = task.to_dict()
    assert stored["scene"]["object"][0]["mjcf_text"] == handle
    (tmp_path / "parts" / "handle.xml").unlink()  # a stored copy needs no file
    assert task_from_dict(stored).digest() == task.digest() != CUP_DIGEST


def test_a_builtin_s_mjcf_fragment_is_read_from_the_builtin_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import demotape.robot.task.load as task_module

    (tmp_path / "mug.toml").write_text(_with("position = [0.45, 0.0]", 'position = [0.45, 0.0]\nmjcf = "handle.xml"'))
    (tmp_path / "handle.xml").write_text('<geom name="cup_handle" type="sphere" size="0.01"/>')
    monkeypatch.setattr(task_module, "_builtin_dir", lambda: tmp_path)
    monkeypatch.chdir(tmp_path.parent)  # not where the fragment is
    assert builtin_names() == ["mug"]
    assert load_task("mug").target.mjcf == '<geom name="cup_handle" type="sphere" size="0.01"/>'


def test_an_mjcf_fragment_becomes_geoms_of_the_object_in_the_sim(tmp_path: Path) -> None:
    from demotape.robot import SimConfig, SimRobot

    handle = '<geom name="cup_handle" type="capsule" fromto="0.045 0 0.03 0.045 0 0.08" size="0.008"'
    (tmp_path / "handle.xml").write_text(handle + ' contype="0" conaffinity="0"/>')
    spec = tmp_path / "mug.toml"
    spec.write_text(_with("position = [0.45, 0.0]", 'position = [0.45, 0.0]\nmjcf = "handle.xml"'))
    with SimRobot(SimConfig(camera_width=32, camera_height=32), task=load_task(spec)) as sim:
        geom = sim.model.geom("cup_handle")
        assert sim.model.body(int(geom.bodyid[0])).name == "cup"


def test_a_real_arm_task_needs_no_scene() -> None:
    goal = "[goal]\ntarget = 'bin'\npoint = [0, 0, 0]\nview = [0, 0, -1]\nstandoff_m = 0.3\n"
    goal += "min_standoff_m = 0.2\nmax_standoff_m = 0.4\n"
    raw = f"format_version = 1\nname = 'bin'\nsim = false\n{goal}[[poses.default]]\noffset = [0, 0, 0]\n"
    from demotape.robot.task._check import parse_task

    task = parse_task(raw, "bin.toml", None)
    assert not task.sim and task.objects == ()


def _doc_example() -> str:
    """The TOML of docs/tasks.md's worked example (the first toml block after its heading)."""
    doc = (ROOT / "docs" / "tasks.md").read_text()
    rest = doc[doc.index("## A worked example") :]
    return re.search(r"```toml\n(.*?)```", rest, re.S).group(1)  # type: ignore[union-attr]


def test_the_worked_example_of_docs_tasks_md_validates_as_the_doc_says(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = (ROOT / "docs" / "tasks.md").read_text()
    monkeypatch.chdir(tmp_path)
    Path("green-box.toml").write_text(_doc_example())
    task = load_task("green-box.toml")
    assert task.name == "green-box" and task.goal.yaw_matters and task.safety is not None
    assert set(task.poses) == {"default", "holdout"}
    assert task_from_dict(task.to_dict()).digest() == task.digest()
    assert main(["tasks", "check", "green-box.toml"]) == 0
    out, _ = capsys.readouterr()
    assert out in doc  # the output the doc shows, digest included
    # ... and the line the doc says the check gives for the box at (1.2, 0), its movable range moved with it.
    far = _doc_example().replace("position = [0.48, 0.05]", "position = [1.2, 0.0]")
    Path("green-box.toml").write_text(far.replace("x = [0.42, 0.55]", "x = [1.15, 1.25]"))
    with pytest.raises(TaskError) as caught:
        load_task("green-box.toml")
    (line,) = caught.value.lines
    assert f"\n{line}\n" in doc


def test_tasks_lists_the_builtins_one_line_each(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tasks"]) == 0
    out, _ = capsys.readouterr()
    assert out.splitlines() == [f"{n}: {load_task(n).description}" for n in builtin_names()]
    assert main(["tasks", "list"]) == 0
    assert capsys.readouterr().out == out


def test_tasks_show_prints_the_shipped_text_or_the_file_s(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tasks", "show", "cup"]) == 0
    assert capsys.readouterr().out == CUP
    path = tmp_path / "mine.toml"
    path.write_text(_with('name = "cup"\ndescription', 'name = "mine"\ndescription'))
    assert main(["tasks", "show", str(path)]) == 0
    assert capsys.readouterr().out == path.read_text()


def test_tasks_show_of_a_bad_spec_prints_its_lines_and_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(_with("hold_s = 0.4", "hold_s = -1").replace("time_limit_s = 60.0", "time_limit_s = 0"))
    assert main(["tasks", "show", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [
        f"{path}: goal.hold_s = -1: must be a number in [0, 10] s",
        f"{path}: goal.time_limit_s = 0: must be a number in [1, 600] s",
    ]
    assert main(["tasks", "show", "nosuchtask"]) == 2
    assert "no task 'nosuchtask': built in are cup" in capsys.readouterr().err


def test_tasks_check_reports_each_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    good.write_text(CUP)
    bad.write_text(_with("format_version = 1", "format_version = 2"))
    assert main(["tasks", "check", str(good)]) == 0
    assert capsys.readouterr().out == f"{good}: ok (task cup, digest {CUP_DIGEST})\n"
    assert main(["tasks", "check", str(bad), str(good), str(tmp_path / "none.toml")]) == 1
    out, err = capsys.readouterr()
    assert out == f"{good}: ok (task cup, digest {CUP_DIGEST})\n"
    assert err.splitlines() == [
        f"{bad}: format_version = 2: must be 1 (this demotape reads task format 1)",
        f"{tmp_path / 'none.toml'}: no such task file",
    ]


def test_tasks_check_imports_no_heavy_library(tmp_path: Path) -> None:
    """A spec is checked without MuJoCo, torch or rerun (robot/task/load.py): a laptop without them can write one."""
    (tmp_path / "t.toml").write_text(CUP)
    code = (
        "import sys\nfrom demotape.cli import main\n"
        f"rc = main(['tasks', 'check', {str(tmp_path / 't.toml')!r}])\n"
        "print(rc, sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'mujoco', 'rerun', 'pyarrow', 'cv2'}))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.splitlines()[-1] == "0 []", done.stdout + done.stderr
