"""A task's `[[stage]]` tables (robot/task/_check_stages.py, docs/tasks.md "World goals and stages"): each bad
value one line naming the file, the key and what is valid, also through `demotape tasks check`; good ones come
back equal through the stored layout; today's tasks have no stages and keep their layout; the example
(examples/tasks/stack.toml) passes `tasks check` as the docs show."""

from __future__ import annotations

from pathlib import Path

import pytest

from demotape.cli import main
from demotape.robot.task.load import TaskError, load_task, task_from_dict
from demotape.robot.task.stages import GraspGoal, PlaceGoal, Stage
from tests._tasks import refused, tasks_check

ROOT = Path(__file__).resolve().parents[2]
STACK = ROOT / "examples" / "tasks" / "stack.toml"
TEXT = STACK.read_text()
GOAL = "# The trial's camera goal"
PRESS = '[[stage]]\nname = "press"\nkind = "force"\ntarget = "tray"\nmin_n = 8\nmax_n = 12\nhold_s = 1.0\n\n'


def _stack(old: str, new: str) -> str:
    """stack.toml with its first `old` replaced by `new`."""
    assert old in TEXT, old
    return TEXT.replace(old, new, 1)


def _press(old: str = "", new: str = "") -> str:
    """stack.toml with a fourth stage, a press on the tray, `old` in it replaced by `new`."""
    return _stack(GOAL, PRESS.replace(old, new, 1) + GOAL)


def _cut(text: str, start: str, end: str) -> str:
    """`text` without the lines from `start` up to `end`."""
    return text[: text.index(start)] + text[text.index(end) :]


PROBE = '[tool]\nkind = "probe"\nlength = 0.12\n\n'
PROBE_TOOL = _cut(TEXT, "[tool]", "# The wrist force/torque sensor").replace(
    "# The wrist force/torque sensor", PROBE + "# The wrist force/torque sensor", 1
)
NO_WRENCH = _cut(_cut(_press(), "[wrench]", "# A camera fixed"), "# Above 30 N", "# The paper's protocol")
PLACE_KEYS = "hold_s, inside, kind, name, size, target, time_limit_s, tolerance_m, yaw_deg, yaw_tolerance_deg"
BAD = [
    pytest.param(
        _stack('target = "cube"\nlift_m', 'target = "block"\nlift_m'),
        "stage[1].target = 'block': must name a scene object: cube, tray",
        id="grasp-missing-object",
    ),
    pytest.param(
        _stack('inside = "tray"', 'inside = "bin"'),
        "stage[2].inside = 'bin': must name a scene object: cube, tray",
        id="place-inside-missing-object",
    ),
    pytest.param(
        _press('target = "tray"', 'target = "button"'),
        "stage[3].target = 'button': must name a scene object: cube, tray",
        id="force-missing-object",
    ),
    pytest.param(
        _stack('target = "cube"\npoint', 'target = "mug"\npoint'),
        "stage[0].target = 'mug': must name a scene object: cube, tray",
        id="view-missing-object",
    ),
    pytest.param(
        _stack('inside = "tray"', "center = [1.25, 0.0]\nsize = [0.2, 0.2]"),
        "stage[2].center = [1.25, 0.0]: with size = [0.2, 0.2] the region spans x [1.15, 1.35] m, y [-0.1, 0.1] m: "
        "it must lie on the table, x in [-0.7, 1.3] m, y in [-1, 1] m",
        id="region-off-the-table-x",
    ),
    pytest.param(
        _stack('inside = "tray"', "center = [0.4, -0.95]\nsize = [0.1, 0.2]"),
        "stage[2].center = [0.4, -0.95]: with size = [0.1, 0.2] the region spans x [0.35, 0.45] m, y [-1.05, -0.85] "
        "m: it must lie on the table, x in [-0.7, 1.3] m, y in [-1, 1] m",
        id="region-off-the-table-y",
    ),
    pytest.param(
        _stack('inside = "tray"', 'inside = "tray"\ncenter = [0.4, 0.0]\nsize = [0.1, 0.1]'),
        "stage[2]: a place goal needs one region: center and size (a rectangle on the table) or inside (another "
        "scene object's footprint); it has center, size, inside",
        id="region-twice",
    ),
    pytest.param(
        _stack('inside = "tray"', "center = [0.4, 0.0]"),
        "stage[2]: a place goal needs one region: center and size (a rectangle on the table) or inside (another "
        "scene object's footprint); it has center",
        id="region-without-size",
    ),
    pytest.param(
        _stack('inside = "tray"', 'inside = "cube"'),
        "stage[2].inside = 'cube': must name another object than stage's target (an object is not inside itself)",
        id="inside-itself",
    ),
    pytest.param(
        _press("max_n = 12", "max_n = 80"),
        "stage[3].max_n = 80: must be at most wrench.range_force = 50 N (the sensor saturates there, so a larger "
        "force is never read)",
        id="force-above-the-sensor-s-range",
    ),
    pytest.param(
        _press("min_n = 8", "min_n = 0"), "stage[3].min_n = 0: must be a number in (0, 5000] N", id="force-min-zero"
    ),
    pytest.param(
        _press("min_n = 8", "min_n = -3"), "stage[3].min_n = -3: must be a number in (0, 5000] N", id="force-negative"
    ),
    pytest.param(
        _press("min_n = 8", "min_n = 12.5"),
        "stage[3].min_n = 12.5: must be at most stage[3].max_n = 12 N",
        id="force-min-above-max",
    ),
    pytest.param(
        _press("max_n = 12\n", ""),
        "stage[3].max_n: is required; it must be a number in (0, 5000] N",
        id="force-max-missing",
    ),
    pytest.param(
        NO_WRENCH,
        "stage[3].kind = 'force': needs a wrist force/torque sensor to read the force: a [wrench] table",
        id="force-without-a-sensor",
    ),
    pytest.param(
        PROBE_TOOL,
        'stage[1].kind = \'grasp\': needs a gripper: a [tool] with kind = "gripper" (the task\'s tool: kind = "probe")',
        id="grasp-with-a-probe",
    ),
    pytest.param(
        _stack('kind = "grasp"', 'kind = "lift"'),
        "stage[1].kind = 'lift': must be one of view, place, force, grasp",
        id="kind-unknown",
    ),
    pytest.param(
        _stack('kind = "grasp"\n', ""),
        "stage[1].kind: is required; it must be one of view, place, force, grasp",
        id="kind-missing",
    ),
    pytest.param(
        _stack('name = "lift"', 'name = "above-cube"'),
        "stage[1].name = 'above-cube': must be unique among the stages; stage[0] has it",
        id="name-twice",
    ),
    pytest.param(
        _stack('name = "lift"', 'name = "Lift!"'),
        "stage[1].name = 'Lift!': must be lowercase letters, digits, - or _ (1-64)",
        id="name-bad",
    ),
    pytest.param(
        _stack("tolerance_m = 0.01 ", "tolerance_m = 0.01\nlift_m = 0.1 "),
        f"unknown key stage[2].lift_m; valid keys: center, {PLACE_KEYS}",
        id="key-of-another-kind",
    ),
    pytest.param(
        _stack("lift_m = 0.05 ", "lift_m = 0 "),
        "stage[1].lift_m = 0: must be a number in (0, 1] m (the base above the table top)",
        id="lift-zero",
    ),
    pytest.param(
        _stack("yaw_tolerance_deg = 20.0 ", "yaw_tolerance_deg = 0 "),
        "stage[2].yaw_tolerance_deg = 0: must be a number in (0, 180] deg",
        id="yaw-tolerance-zero",
    ),
    pytest.param(
        _stack("time_limit_s = 40.0", "time_limit_s = 0.5"),
        "stage[2].time_limit_s = 0.5: must be a number in [1, 600] s",
        id="time-limit",
    ),
    pytest.param(
        _stack("standoff_m = 0.25\nmin", "standoff_m = 0.5\nmin"),
        "stage[0].standoff_m = 0.5: must lie in [min_standoff_m, max_standoff_m] = [0.15, 0.35] m",
        id="view-as-the-goal-is-read",
    ),
    pytest.param(
        _cut(TEXT, "# The stages, in order", GOAL).replace('physics = "dynamic"', 'physics = "dynamic"\nstage = 3', 1),
        "stage = 3: must be a non-empty list of tables",
        id="stage-not-a-list",
    ),
]


@pytest.mark.parametrize(("text", "line"), BAD)
def test_a_bad_stage_value_is_one_line_naming_the_file_the_key_and_what_is_valid(
    text: str, line: str, tmp_path: Path
) -> None:
    path, lines = refused(text, tmp_path)
    assert lines == [f"{path}: {line}"]


@pytest.mark.parametrize(("text", "line"), BAD[::5])
def test_tasks_check_prints_that_line_and_fails(
    text: str, line: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, code = tasks_check(text, tmp_path)
    assert code == 1
    out, err = capsys.readouterr()
    assert out == "" and err == f"{path}: {line}\n"


def test_every_bad_stage_value_is_its_own_line(tmp_path: Path) -> None:
    text = (
        _press("max_n = 12", "max_n = 80")
        .replace('kind = "grasp"', 'kind = "lift"', 1)
        .replace('inside = "tray"', 'inside = "bin"', 1)
        .replace('name = "on-tray"', 'name = "lift"', 1)
    )
    path = tmp_path / "spec.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as caught:
        load_task(path)
    assert [line.split(": ", 2)[1] for line in caught.value.lines] == [
        "stage[1].kind = 'lift'",
        "stage[2].name = 'lift'",
        "stage[2].inside = 'bin'",
        "stage[3].max_n = 80",
    ]


def test_the_example_loads_its_stages_and_comes_back_equal_through_the_stored_layout(tmp_path: Path) -> None:
    task = load_task(STACK)
    view, lift, place = task.stages
    assert (view.name, view.kind, view.time_limit_s, view.goal.hold_s) == ("above-cube", "view", 30.0, 0.2)
    assert view.goal.target == "cube" and view.goal.point == (0.0, 0.0, 0.04)
    assert lift == Stage("lift", GraspGoal("cube", lift_m=0.05, hold_s=0.5), 30.0)
    assert place == Stage("on-tray", PlaceGoal("cube", inside="tray", tolerance_m=0.01, yaw_deg=0.0,
                                               yaw_tolerance_deg=20.0, hold_s=0.5), 40.0)  # fmt: skip
    stored = task.to_dict()
    assert stored["stage"][1] == {
        "name": "lift", "kind": "grasp", "target": "cube", "lift_m": 0.05, "hold_s": 0.5, "time_limit_s": 30.0
    }  # fmt: skip
    again = task_from_dict(stored)
    assert again == task and again.digest() == task.digest()
    region = _press().replace('inside = "tray"', "center = [0.45, 0.2]\nsize = [0.16, 0.16]", 1)
    path = tmp_path / "region.toml"
    path.write_text(region)
    other = load_task(path)
    assert other.stages[2].goal == PlaceGoal("cube", (0.45, 0.2), (0.16, 0.16), None, 0.01, 0.0, 20.0, 0.5)
    assert other.stages[3].kind == "force" and other.stages[3].goal.min_n == 8.0
    assert task_from_dict(other.to_dict()) == other and other.digest() != task.digest()


@pytest.mark.parametrize("name", ["cup", "cup-varied", "mug", "shelf"])  # the contact tasks have them
def test_today_s_tasks_have_no_stage_in_their_stored_layout(name: str) -> None:
    task = load_task(name)
    assert task.stages == () and "stage" not in task.to_dict()


def test_the_example_passes_tasks_check_as_docs_tasks_md_shows(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    assert main(["tasks", "check", "examples/tasks/stack.toml"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("examples/tasks/stack.toml: ok (task stack, digest ")
    assert out in (ROOT / "docs" / "tasks.md").read_text()  # its digest included
