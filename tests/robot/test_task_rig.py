"""A task's physics, tool, wrench sensor, cameras and force limit (robot/task/_check_rig.py, docs/tasks.md):
each bad value is one line naming the file, the key and what is valid, also through `demotape tasks check`;
good ones reach the Task's dataclasses and come back equal through the stored layout; today's tasks keep
their layout; the example scenes load."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.cli import main
from demotape.robot.task.load import TaskError, builtin_text, load_task, task_from_dict
from demotape.robot.task.rig import CameraSpec, ToolSpec, WrenchSpec
from tests._tasks import refused, tasks_check

ROOT = Path(__file__).resolve().parents[2]
TOUCH = ROOT / "examples" / "tasks" / "touch.toml"
GRIP = ROOT / "examples" / "tasks" / "grip.toml"
TOUCH_TEXT, GRIP_TEXT, CUP = TOUCH.read_text(), GRIP.read_text(), builtin_text("cup")
_TOOL_AT = TOUCH_TEXT.index("[tool]\n")
TOUCH_TOOL = TOUCH_TEXT[_TOOL_AT : TOUCH_TEXT.index("\n\n", _TOOL_AT) + 2]  # its [tool] table
DYNAMIC_ONLY = 'needs physics = "dynamic" (a kinematic world has no masses, friction or contact forces)'


def _touch(old: str, new: str) -> str:
    """touch.toml with its first `old` replaced by `new`."""
    assert old in TOUCH_TEXT, old
    return TOUCH_TEXT.replace(old, new, 1)


def _grip(old: str, new: str) -> str:
    assert old in GRIP_TEXT, old
    return GRIP_TEXT.replace(old, new, 1)


def _cup(old: str, new: str) -> str:
    assert old in CUP, old
    return CUP.replace(old, new, 1)


def _without_wrench() -> str:
    """touch.toml without its `[wrench]` table."""
    start, end = TOUCH_TEXT.index("# The wrist force/torque sensor"), TOUCH_TEXT.index("# A camera fixed")
    return TOUCH_TEXT[:start] + TOUCH_TEXT[end:]


TOOL = 'kind = "probe"'
CAM = 'name = "scene"'
FORCE = "max_force = 30.0 "
# (the spec's text, the whole error line after "FILE: ")
BAD = [
    pytest.param(
        _touch('physics = "dynamic"', 'physics = "dynamics"'),
        "physics = 'dynamics': must be one of kinematic, dynamic",
        id="physics-unknown",
    ),
    pytest.param(
        _touch('physics = "dynamic"', "physics = 1"),
        "physics = 1: must be one of kinematic, dynamic",
        id="physics-number",
    ),
    # [tool]
    pytest.param(
        _touch(TOOL, 'kind = "hammer"'), "tool.kind = 'hammer': must be one of probe, pusher, gripper", id="tool-kind"
    ),
    pytest.param(
        _touch(TOOL, ""), "tool.kind: is required; it must be one of probe, pusher, gripper", id="tool-kind-missing"
    ),
    pytest.param(
        _touch("length = 0.10 ", "length = 0.5 "),
        "tool.length = 0.5: must be a number in [0.02, 0.4] m (flange to tip)",
        id="tool-too-long",
    ),
    pytest.param(
        _touch("length = 0.10 ", "length = 0.01 "),
        "tool.length = 0.01: must be a number in [0.02, 0.4] m (flange to tip)",
        id="tool-too-short",
    ),
    pytest.param(
        _touch("radius = 0.008 ", "radius = 0 "),
        "tool.radius = 0: must be a number in [0.002, 0.05] m",
        id="tool-radius",
    ),
    pytest.param(
        _touch("mass = 0.15 ", "mass = 0 "),
        "tool.mass = 0: must be a number in (0, 5] kg (the UR5e's payload is 5 kg)",
        id="tool-massless",
    ),
    pytest.param(
        _touch(TOOL, TOOL + "\nstroke = 0.05"),
        'tool.stroke = 0.05: is only for a gripper (tool.kind = "probe" has none)',
        id="stroke-on-a-probe",
    ),
    pytest.param(
        _touch(TOOL, 'kind = "pusher"\ngrip_force = 20'),
        'tool.grip_force = 20: is only for a gripper (tool.kind = "pusher" has none)',
        id="grip-force-on-a-pusher",
    ),
    pytest.param(
        _touch(TOOL, TOOL + "\nwidth = 0.05"),
        'tool.width = 0.05: is only for a pusher or a gripper (tool.kind = "probe" has none)',
        id="width-on-a-probe",
    ),
    pytest.param(
        _grip("stroke = 0.06 ", "stroke = 0.3 "), "tool.stroke = 0.3: must be a number in [0.005, 0.2] m", id="stroke"
    ),
    pytest.param(
        _grip("grip_force = 40.0 ", "grip_force = 500 "),
        "tool.grip_force = 500: must be a number in [1, 250] N",
        id="grip-force",
    ),
    pytest.param(
        _grip("width = 0.09 ", "width = 0.5 "), "tool.width = 0.5: must be a number in [0.01, 0.2] m", id="palm-width"
    ),
    pytest.param(
        _touch(TOOL, TOOL + "\nrgba = [1, 0, 0]"),
        "tool.rgba = [1, 0, 0]: must be 4 numbers in [0, 1]",
        id="tool-rgba",
    ),
    pytest.param(
        _touch(TOOL, TOOL + '\ncolour = "red"'),
        "unknown key tool.colour; valid keys: grip_force, kind, length, mass, radius, rgba, stroke, width",
        id="tool-unknown-key",
    ),
    pytest.param(
        _cup('name = "cup"\n', 'name = "cup"\ntool = 3\n'), "tool = 3: must be a table", id="tool-not-a-table"
    ),
    # [wrench]
    pytest.param(
        _cup("[start]", "[wrench]\nrate_hz = 125\n\n[start]"), "wrench: " + DYNAMIC_ONLY, id="wrench-kinematic"
    ),
    pytest.param(
        _touch('physics = "dynamic"', 'physics = "kinematic"')
        .replace("mass = 0.2 ", "", 1)
        .replace("friction = 0.8 ", "", 1)
        .replace(TOUCH_TOOL, "", 1),  # the tool's own line: test_a_tool_needs_a_dynamic_sim
        "wrench: " + DYNAMIC_ONLY,
        id="wrench-physics-kinematic",
    ),
    pytest.param(
        _touch("rate_hz = 125 ", "rate_hz = 100 "),
        "wrench.rate_hz = 100: must be one of 125, 250, 500 Hz (every 4th, 2nd or 500 Hz physics step)",
        id="wrench-rate",
    ),
    pytest.param(
        _touch("noise_force = 0.05 ", "noise_force = -0.1 "),
        "wrench.noise_force = -0.1: must be a number in [0, 10] N (standard deviation)",
        id="wrench-noise-force",
    ),
    pytest.param(
        _touch("noise_torque = 0.003 ", "noise_torque = -1 "),
        "wrench.noise_torque = -1: must be a number in [0, 1] N m (standard deviation)",
        id="wrench-noise-torque",
    ),
    pytest.param(
        _touch("rate_hz = 125 ", "rate_hz = 125\nbias = [0, 0, 1, 0, 0]"),
        "wrench.bias = [0, 0, 1, 0, 0]: must be 6 numbers in [-5000, 5000] (fx, fy, fz [N], tx, ty, tz [N m])",
        id="wrench-bias-count",
    ),
    pytest.param(
        _touch("rate_hz = 125 ", "rate_hz = 125\nbias = [0, 0, 60, 0, 0, 0]"),
        "wrench.bias = [0.0, 0.0, 60.0, 0.0, 0.0, 0.0]: must be within the sensor's range: each force component "
        "below wrench.range_force = 50 N, each torque below wrench.range_torque = 10 N m",
        id="wrench-bias-beyond-range",
    ),
    pytest.param(
        _touch("rate_hz = 125 ", "rate_hz = 125\ndrift = [0, 0, 0, 0, 0, 12]"),
        "wrench.drift = [0.0, 0.0, 0.0, 0.0, 0.0, 12.0]: must be within the sensor's range per minute: each force "
        "component below wrench.range_force = 50 N, each torque below wrench.range_torque = 10 N m",
        id="wrench-drift-beyond-range",
    ),
    pytest.param(
        _touch("range_force = 50.0 ", "range_force = 0 "),
        "wrench.range_force = 0: must be a number in (0, 5000] N",
        id="wrench-range-force",
    ),
    pytest.param(
        _touch("range_torque = 10.0 ", "range_torque = -10 "),
        "wrench.range_torque = -10: must be a number in (0, 500] N m",
        id="wrench-range-torque",
    ),
    # [[camera]]
    pytest.param(
        _touch(CAM, 'name = "wrist"'),
        "camera[0].name = 'wrist': is the wrist camera's, which every task has (\"wrist\"): name this one otherwise",
        id="camera-named-wrist",
    ),
    pytest.param(
        _touch(CAM, 'name = "Scene Cam"'),
        "camera[0].name = 'Scene Cam': must be lowercase letters, digits, - or _ (1-64)",
        id="camera-name-characters",
    ),
    pytest.param(
        _touch(
            "[[camera]]",
            '[[camera]]\nname = "scene"\nmount = "world"\nposition = [1, 0, 1]\nlook_at = [0, 0, 0]\n\n[[camera]]',
        ),
        "camera[1].name = 'scene': must be unique among the cameras; camera[0] has it",
        id="camera-name-twice",
    ),
    pytest.param(
        _touch('mount = "world"', 'mount = "ceiling"'),
        "camera[0].mount = 'ceiling': must be one of flange, world",
        id="camera-mount",
    ),
    pytest.param(
        _touch("position = [1.1, -0.55, 0.5] ", ""),
        "camera[0].position: is required; it must be 3 numbers in [-3, 3] m, in the mount's frame",
        id="camera-position-missing",
    ),
    pytest.param(
        _touch("look_at = [0.42, 0.0, 0.25] ", "look_at = [1.1, -0.55, 0.5] "),
        "camera[0].look_at = [1.1, -0.55, 0.5]: must differ from camera[0].position (the camera looks from it to here)",
        id="camera-looks-at-itself",
    ),
    pytest.param(
        _touch("width = 224 ", "width = 8 "),
        "camera[0].width = 8: must be an integer in [16, 4096] px",
        id="camera-width",
    ),
    pytest.param(
        _touch("height = 224\n", "height = 224.5\n"),
        "camera[0].height = 224.5: must be an integer in [16, 4096] px",
        id="camera-height-fraction",
    ),
    pytest.param(
        _touch("fovy_deg = 60.0 ", "fovy_deg = 175 "),
        "camera[0].fovy_deg = 175: must be a number in [1, 170] deg",
        id="camera-fovy",
    ),
    pytest.param(
        _touch("rate_hz = 30.0 ", "rate_hz = 60 "),
        "camera[0].rate_hz = 60: must be a number in (0, 30] Hz (at most the control rate: one frame a tick)",
        id="camera-faster-than-the-loop",
    ),
    pytest.param(
        _touch("rate_hz = 30.0 ", "rate_hz = 0 "),
        "camera[0].rate_hz = 0: must be a number in (0, 30] Hz (at most the control rate: one frame a tick)",
        id="camera-rate-zero",
    ),
    pytest.param(
        _touch(CAM, CAM + "\nexposure = 1"),
        "unknown key camera[0].exposure; valid keys: fovy_deg, height, look_at, mount, name, position, rate_hz, width",
        id="camera-unknown-key",
    ),
    pytest.param(
        _cup('name = "cup"\n', 'name = "cup"\ncamera = "scene"\n'),
        "camera = 'scene': must be a non-empty list of tables",
        id="camera-not-a-list",
    ),
    # [safety.force]
    pytest.param(
        _touch(FORCE, "max_force = 0 "), "safety.force.max_force = 0: must be a number in (0, 2000] N", id="force-zero"
    ),
    pytest.param(
        _touch("max_torque = 5.0 ", "max_torque = true "),
        "safety.force.max_torque = True: must be a number in (0, 200] N m",
        id="force-torque-bool",
    ),
    pytest.param(
        _touch("retreat_speed = 0.05 ", "retreat_speed = 2 "),
        "safety.force.retreat_speed = 2: must be a number in (0, 0.5] m/s",
        id="force-retreat-speed",
    ),
    pytest.param(
        _touch("retreat_angular = 0.2 ", "retreat_angular = -0.2 "),
        "safety.force.retreat_angular = -0.2: must be a number in (0, 2] rad/s",
        id="force-retreat-angular",
    ),
    pytest.param(
        _touch(FORCE, FORCE + "\nmin_force = 1"),
        "unknown key safety.force.min_force; valid keys: max_force, max_torque, retreat_angular, retreat_speed",
        id="force-unknown-key",
    ),
    pytest.param(
        _touch(FORCE, "max_force = 60 "),
        "safety.force.max_force = 60: must be below wrench.range_force = 50 N (the sensor saturates there, so the "
        "limit would never be passed)",
        id="force-above-the-sensor-range",
    ),
    pytest.param(
        _without_wrench(),
        "safety.force: needs a wrist force/torque sensor to read it: a [wrench] table",
        id="force-without-a-sensor",
    ),
    # the objects' physical keys
    pytest.param(
        _cup("position = [0.45, 0.0]", "position = [0.45, 0.0]\nmass = 0.2"),
        "scene.object[0].mass = 0.2: " + DYNAMIC_ONLY,
        id="mass-kinematic",
    ),
    pytest.param(
        _cup("position = [0.45, 0.0]", "position = [0.45, 0.0]\nfixed = true"),
        "scene.object[0].fixed = True: " + DYNAMIC_ONLY,
        id="fixed-kinematic",
    ),
    pytest.param(
        _touch("mass = 0.2 ", "mass = -0.2 "), "scene.object[0].mass = -0.2: must be a number in (0, 100] kg", id="mass"
    ),
    pytest.param(
        _touch("friction = 0.8 ", "friction = 6 "),
        "scene.object[0].friction = 6: must be a number in [0, 5] (sliding friction coefficient)",
        id="friction",
    ),
    pytest.param(
        _touch("friction = 0.8 ", 'fixed = "yes" '),
        "scene.object[0].fixed = 'yes': must be true or false",
        id="fixed-not-a-flag",
    ),
]


@pytest.mark.parametrize(("text", "line"), BAD)
def test_a_bad_value_is_one_line_naming_the_file_the_key_and_what_is_valid(
    text: str, line: str, tmp_path: Path
) -> None:
    path, lines = refused(text, tmp_path)
    assert lines == [f"{path}: {line}"]


@pytest.mark.parametrize(("text", "line"), BAD[::6])
def test_tasks_check_prints_that_line_and_fails(
    text: str, line: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, code = tasks_check(text, tmp_path)
    assert code == 1
    out, err = capsys.readouterr()
    assert out == "" and err == f"{path}: {line}\n"


def test_every_bad_value_of_the_new_keys_is_its_own_line(tmp_path: Path) -> None:
    text = (
        _touch("length = 0.10 ", "length = 0.5 ")
        .replace("rate_hz = 125 ", "rate_hz = 100 ", 1)
        .replace('name = "scene"', 'name = "wrist"', 1)
        .replace("max_torque = 5.0 ", "max_torque = 0 ", 1)
        .replace("friction = 0.8 ", "friction = -1 ", 1)
    )
    path = tmp_path / "spec.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as caught:
        load_task(path)
    assert [line.split(": ", 2)[1] for line in caught.value.lines] == [
        "scene.object[0].friction = -1",
        "safety.force.max_torque = 0",
        "tool.length = 0.5",
        "wrench.rate_hz = 100",
        "camera[0].name = 'wrist'",
    ]


def test_the_example_scenes_load_into_the_contract_s_dataclasses() -> None:
    touch, grip = load_task(TOUCH), load_task(GRIP)
    assert touch.dynamic and touch.physics == "dynamic"
    assert touch.tool == ToolSpec("probe", length=0.10, radius=0.008, mass=0.15)
    assert touch.wrench == WrenchSpec(rate_hz=125.0, noise_force=0.05, noise_torque=0.003)
    assert touch.cameras == (CameraSpec("scene", "world", (1.1, -0.55, 0.5), (0.42, 0.0, 0.25), 224, 224, 60.0, 30.0),)
    assert touch.workspace().force is not None and touch.workspace().force.max_force == 30.0
    assert (touch.target.mass, touch.target.friction, touch.target.fixed) == (0.2, 0.8, False)
    assert grip.tool is not None and grip.tool.has_gripper and grip.tool.stroke == 0.06 and grip.tool.width == 0.09
    cube = grip.target
    assert cube.name == "cube" and cube.parts[0].size == (0.04, 0.04, 0.04) and cube.mass == 0.1
    assert grip.tool.stroke > cube.parts[0].size[0]  # small enough to grasp
    # The probe ends above the cup's rim at the goal (the goal's standoff is the flange's).
    assert touch.goal.standoff_m - touch.tool.length >= 0.1
    assert grip.goal.standoff_m - grip.tool.length >= 0.1


def test_the_example_scenes_pass_tasks_check_as_docs_tasks_md_shows(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    assert main(["tasks", "check", "examples/tasks/touch.toml", "examples/tasks/grip.toml"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert [line.split(": ok (task ")[0] for line in lines] == ["examples/tasks/touch.toml", "examples/tasks/grip.toml"]
    assert lines[0].endswith("; dynamic; tool probe; wrench 125 Hz; cameras wrist, scene)")
    assert lines[1].endswith("; dynamic; tool gripper; wrench 125 Hz; cameras wrist, scene)")
    assert out in (ROOT / "docs" / "tasks.md").read_text()  # digests included


def _everything() -> str:
    """touch.toml with every new key away from its default: a pusher, a biased drifting 500 Hz sensor, a flange
    camera beside the world one, a fixed object, a friction-free one."""
    text = _touch(TOOL, 'kind = "pusher"\nwidth = 0.07\nrgba = [0.1, 0.2, 0.3, 0.5]')
    text = text.replace(
        "rate_hz = 125 ", "rate_hz = 500\nbias = [0.5, -0.25, 1, 0.01, 0, -0.02]\ndrift = [0, 0, 0.1, 0, 0.001, 0]", 1
    )
    flange = (
        '[[camera]]\nname = "side-1"\nmount = "flange"\nposition = [0.05, 0.0, 0.02]\nlook_at = [0.0, 0.0, 0.15]\n'
        "width = 96\nheight = 72\nfovy_deg = 75\nrate_hz = 15\n\n"
    )
    text = text.replace("# The default workspace", flange + "# The default workspace", 1)
    box = '[[scene.object]]\nname = "block"\nshape = "box"\nsize = [0.05, 0.05, 0.05]\nposition = [0.6, 0.3]\n'
    box += "fixed = true\n\n"
    text = text.replace("[[scene.object]]", box + "[[scene.object]]", 1)
    return text.replace("friction = 0.8 ", "friction = 0 ", 1)


@pytest.mark.parametrize("which", ["touch", "grip", "everything"])
def test_the_stored_layout_gives_an_equal_task_with_its_digest(which: str, tmp_path: Path) -> None:
    path = tmp_path / f"{which}.toml"
    path.write_text({"touch": TOUCH_TEXT, "grip": GRIP_TEXT, "everything": _everything()}[which])
    task = load_task(path)
    again = task_from_dict(task.to_dict())
    assert again == task and again.digest() == task.digest()
    if which == "everything":
        assert task.tool == ToolSpec("pusher", width=0.07, rgba=(0.1, 0.2, 0.3, 0.5), length=0.10, mass=0.15)
        assert task.wrench is not None and task.wrench.bias == (0.5, -0.25, 1.0, 0.01, 0.0, -0.02)
        assert task.wrench.rate_hz == 500.0 and task.wrench.drift[2] == 0.1
        assert [c.name for c in task.cameras] == ["scene", "side-1"] and task.cameras[1].mount == "flange"
        assert task.cameras[1].width == 96 and type(task.cameras[1].width) is int
        assert [(o.name, o.fixed, o.friction) for o in task.objects] == [("block", True, None), ("cup", False, 0.0)]
        stored = task.to_dict()
        assert stored["physics"] == "dynamic" and stored["safety"]["force"]["max_force"] == 30.0
        assert "stroke" not in stored["tool"] and stored["scene"]["object"][0]["fixed"] is True


def test_each_key_changes_the_digest(tmp_path: Path) -> None:
    """The digest is the spec's content: a new sensor, tool or physics is another task."""
    digests = set()
    for i, text in enumerate(
        [
            TOUCH_TEXT,
            _touch("length = 0.10 ", "length = 0.11 "),
            _touch("rate_hz = 125 ", "rate_hz = 250 "),
            _touch("width = 224 ", "width = 225 "),
            _touch(FORCE, "max_force = 31 "),
            _touch("mass = 0.2 ", "mass = 0.21 "),
        ]
    ):
        (tmp_path / f"{i}.toml").write_text(text)
        digests.add(load_task(tmp_path / f"{i}.toml").digest())
    assert len(digests) == 6


@pytest.mark.parametrize("name", ["cup", "cup-varied", "mug", "shelf"])  # the contact tasks have them
def test_today_s_tasks_have_none_of_the_new_keys(name: str) -> None:
    task = load_task(name)
    assert (task.physics, task.tool, task.wrench, task.cameras) == ("kinematic", None, None, ())
    assert all((o.mass, o.friction, o.fixed) == (None, None, False) for o in task.objects)
    stored = task.to_dict()
    assert not {"physics", "tool", "wrench", "camera"} & set(stored)
    assert all(not {"mass", "friction", "fixed"} & set(o) for o in stored["scene"]["object"])


def test_a_tool_needs_a_dynamic_sim_and_a_real_arm_task_s_force_limit_needs_no_sim_sensor(tmp_path: Path) -> None:
    path = tmp_path / "drawn.toml"
    path.write_text(_cup("[goal]", '[tool]\nkind = "probe"\n\n[goal]'))
    with pytest.raises(TaskError) as err:
        load_task(path)
    assert err.value.lines == [f"{path}: tool: {DYNAMIC_ONLY}"]
    # a real arm's task may describe its tool whatever physics says
    path.write_text(_cup('name = "cup"\n', 'name = "cup"\nsim = false\n') + '[tool]\nkind = "probe"\n')
    assert load_task(path).tool == ToolSpec("probe")
    # sim = false: the arm reads the UR's own TCP wrench, so [safety.force] needs no [wrench].
    real = "[safety]\n[[safety.sphere]]\ncenter = [0.0, 0.0, 0.1625]\nradius = 0.8\n[safety.force]\nmax_force = 20\n"
    path.write_text(_cup('name = "cup"\n', 'name = "cup"\nsim = false\n') + real)
    ws = load_task(path).workspace()
    assert ws.force is not None and (ws.force.max_force, ws.force.max_torque) == (20, 5.0)


def test_tasks_show_prints_the_new_tables(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tasks", "show", str(TOUCH)]) == 0
    out = capsys.readouterr().out
    assert out == TOUCH_TEXT
    for table in ("[tool]", "[wrench]", "[[camera]]", "[safety.force]", 'physics = "dynamic"'):
        assert f"\n{table}" in out


def test_a_task_built_from_the_dataclasses_reads_back_from_its_stored_copy() -> None:
    """What a session stores of a task made in code (tests/_sensors.py's cup with a `scene` camera; a dynamic cup
    with every part) is read back by the slicer and the views through `task_from_dict`: it must validate."""
    from dataclasses import replace

    from tests._sensors import SCENE_CAMERA

    cup = load_task("cup")
    for task in (
        replace(cup, cameras=(SCENE_CAMERA,)),
        replace(
            cup,
            physics="dynamic",
            tool=ToolSpec("gripper"),
            wrench=WrenchSpec(rate_hz=250.0),
            cameras=(SCENE_CAMERA,),
            objects=tuple(replace(o, mass=0.3, friction=1.2) for o in cup.objects),
        ),
    ):
        again = task_from_dict(task.to_dict())
        assert again == replace(task, source=again.source) and again.digest() == task.digest()
