"""`demotape check` on a staged task's sessions: a real recording of examples/tasks/stack.toml with its "lift"
stage's time limit cut to 1 s (a grasp takes the teacher about 9 s), so the teacher finishes "above-cube", runs
out of time at "lift" and discards each demo, and rewrites of its /events (without the discards, which live in
the edits beside the file) where every demo finishes every stage, where one runs out of time, where the demos
just end at lift, and where none were recorded (an older recorder's session); a task without stages checks as
before."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from demotape.cli import main
from demotape.dataset.check import CheckReport, check, fix_commands, stage_lines
from demotape.recorder import RecordConfig, RecorderError, record_session, ros2, topics
from demotape.recorder.config import CheckConfig
from demotape.recorder.curate import edit_session, session_demos

from .test_check import SEC, Fault, rewrite

ROOT = Path(__file__).resolve().parents[2]
STACK = ROOT / "examples" / "tasks" / "stack.toml"
STAGE_CHECKS = {"stage_not_reached", "no_stage_events", "low_stage_success"}
# The recording's demos as its /events say (seed 2): "above-cube" done in these times [s], each ends at "lift".
VIEW_S = (2.767, 2.233, 0.967)
# Frames compared by their bytes only (no 1/8-scale decode): the stage rules do not look at frames.
FAST = CheckConfig(frozen_diff=0)
SCENE = topics.camera_image("scene").name
HEAD = "(above-cube, lift, on-tray):"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """36 s of the stack task, its lift stage limited to 1 s, at 32 px: three demos, each discarded at lift."""
    out = tmp_path_factory.mktemp("stack")
    spec = STACK.read_text()
    lift = spec.index('name = "lift"')
    limit = spec.index("time_limit_s = 30.0", lift)
    task = out / "stack-short-lift.toml"
    task.write_text(spec[:limit] + "time_limit_s = 1.0" + spec[limit + len("time_limit_s = 30.0") :])
    return record_session(RecordConfig(out_dir=out, minutes=0.6, seed=2, camera_size=32, task=str(task))).path


@pytest.fixture(scope="module")
def staged(recorded: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The recording as it is, without the teacher's discards (they live beside it): three kept demos, each
    stopped at lift where its limit ran out, as the demos a person ended there."""
    return rewrite(recorded, tmp_path_factory.mktemp("kept") / recorded.name, lambda *_: None)


@pytest.fixture(scope="module")
def report(staged: Path) -> CheckReport:
    return check([staged], FAST)


@pytest.fixture(scope="module")
def ends(staged: Path) -> list[int]:
    """Each demo's end [ns] (the stamp of its button-off message)."""
    info = session_demos(staged)
    assert len(info.starts) == 3
    return [int(t) for t in info.ends]


def _event(kind: str, message: str) -> bytes:
    return ros2.string_msg(json.dumps({"kind": kind, "message": message}))


def _finish(ends: list[int], times: dict[int, tuple[float, float]], early: dict[int, int] | None = None) -> Fault:
    """Each demo in `times` finishes "lift" and "on-tray" in the times given [s] (instead of its
    `stage_stopped`); a demo in `early` has its `stage_stopped` moved that many ns before its end (past a time
    limit). The scene camera's frames are left out: the stage rules do not read them, and its JPEGs are most
    of what check decodes."""
    early = early or {}

    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        if topic == SCENE:
            return []
        if topic != topics.EVENTS.name or json.loads(msg.data)["kind"] != "stage_stopped":
            return None
        demo = ends.index(t)
        if demo in early:
            return [(t - early[demo], ros2.string_msg(msg.data))]
        if demo not in times:
            return None
        lift, tray = times[demo]
        return [
            (t - SEC // 10, _event("stage_done", f"lift in {lift:.3f} s")),
            (t - SEC // 10, _event("stage_start", "on-tray")),
            (t - SEC // 30, _event("stage_done", f"on-tray in {tray:.3f} s")),
        ]

    return fault


@pytest.fixture(scope="module")
def mixed(staged: Path, ends: list[int], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Demos 0 and 1 finish every stage; demo 2 runs out of time at lift (0.1 s before its end)."""
    out = tmp_path_factory.mktemp("mixed") / "mixed.mcap"
    return rewrite(staged, out, _finish(ends, {0: (1.25, 2.0), 1: (1.5, 3.0)}, {2: SEC // 10}))


def _stage_findings(report: CheckReport) -> list[tuple[str, int | None, str, bool]]:
    (r,) = report.inputs
    return [(f.check, f.demo, f.detail, f.whole_demo) for f in r.findings if f.check in STAGE_CHECKS]


def _lines(report: CheckReport) -> list[str]:
    """The stage summary lines `check` prints for the report's one input."""
    (r,) = report.inputs
    return [] if r.stages is None else stage_lines(r.label, r.stages)


def test_a_real_staged_session_reports_where_each_demo_stopped(
    staged: Path, report: CheckReport, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _stage_findings(report) == [
        *(
            ("stage_not_reached", k, f"ended at lift (stage 2 of 3): above-cube done in {s:.2f} s", True)
            for k, s in enumerate(VIEW_S)
        ),
        ("low_stage_success", None, "0 of 3 demos reached every stage (0%), below 95%", False),
    ]
    (r,) = report.inputs
    assert r.stages == {
        "stages": ["above-cube", "lift", "on-tray"],
        "demos": 3,
        "judged": 3,
        "finished": 0,
        "share": 0.0,
        "dropped": 0,
        "kept": 3,
        "kept_finished": 0,
        "per_stage": [
            {"stage": "above-cube", "reached": 3, "median_s": 2.233, "stopped": 0, "out_of_time": 0},
            {"stage": "lift", "reached": 0, "median_s": None, "stopped": 3, "out_of_time": 0},
            {"stage": "on-tray", "reached": 0, "median_s": None, "stopped": 0, "out_of_time": 0},
        ],
    }
    assert r.demos[1]["stages"] == {
        "finished": False,
        "done": [{"stage": "above-cube", "seconds": 2.233}],
        "stopped_at": "lift",
        "out_of_time": False,
        "events": 4,
    }
    out = json.loads(json.dumps(report.to_dict()))  # --json's object
    assert out["inputs"][0]["stages"] == r.stages and out["thresholds"]["min_stage_success"] == 0.95
    assert f"demotape demos drop {staged} 0 1 2" in fix_commands(report)  # the unfinished demos
    # the command line prints the summary after the table; a share threshold of 0 is never missed
    assert main(["check", str(staged), "--frozen-diff", "0", "--min-stage-success", "0"]) == 1
    printed = capsys.readouterr().out
    assert "stage_not_reached" in printed and "low_stage_success" not in printed
    assert printed.splitlines()[-4:] == [
        f"stages of {staged.name} {HEAD} 0 of 3 demos reached every stage (0%); 0 dropped; kept: 0 of 3",
        "  above-cube  reached by 3 of 3, median 2.23 s",
        "  lift        reached by 0 of 3; 3 stopped here",
        "  on-tray     reached by 0 of 3",
    ]


def test_demos_that_finish_every_stage_pass(staged: Path, ends: list[int], tmp_path: Path) -> None:
    done = rewrite(staged, tmp_path / "done.mcap", _finish(ends, {0: (1.25, 2.0), 1: (1.5, 3.0), 2: (0.75, 2.5)}))
    report = check([done], FAST)
    assert _stage_findings(report) == []
    assert _lines(report) == [
        f"stages of {done.name} {HEAD} 3 of 3 demos reached every stage (100%); 0 dropped; kept: 3 of 3",
        "  above-cube  reached by 3 of 3, median 2.23 s",
        "  lift        reached by 3 of 3, median 1.25 s",
        "  on-tray     reached by 3 of 3, median 2.50 s",
    ]


def test_a_demo_out_of_time_and_the_share_threshold(mixed: Path) -> None:
    report = check([mixed], FAST)
    timed = "ran out of time at lift (stage 2 of 3), past its 1 s limit: above-cube done in 0.97 s"
    assert _stage_findings(report) == [
        ("stage_not_reached", 2, timed, True),
        ("low_stage_success", None, "2 of 3 demos reached every stage (67%), below 95%", False),
    ]
    assert _lines(report) == [
        f"stages of {mixed.name} {HEAD} 2 of 3 demos reached every stage (67%); 0 dropped; kept: 2 of 3",
        "  above-cube  reached by 3 of 3, median 2.23 s",
        "  lift        reached by 2 of 3, median 1.38 s; 1 stopped here (1 out of time)",
        "  on-tray     reached by 2 of 3, median 2.50 s",
    ]
    with pytest.raises(RecorderError, match=r"CheckConfig\.min_stage_success must be in \[0, 1\], got 1.5"):
        CheckConfig(min_stage_success=1.5)


def test_dropped_demos_are_not_judged_but_count_in_the_share(mixed: Path, tmp_path: Path) -> None:
    path = tmp_path / mixed.name
    shutil.copyfile(mixed, path)  # the edits go beside the copy
    edit_session(path, "drop", (1,))  # a demo that finished: the kept ones are 1 of 2
    report = check([path], FAST)
    assert [f[:2] for f in _stage_findings(report)] == [("stage_not_reached", 2), ("low_stage_success", None)]
    assert _lines(report)[0].endswith("2 of 3 demos reached every stage (67%); 1 dropped; kept: 1 of 2")
    assert report.inputs[0].demos[1]["status"] == "dropped"


def _without_events(drop: Callable[[dict[str, str]], bool]) -> Fault:
    """Leaves out the events `drop` says (and the scene camera's frames, as `_finish` does)."""

    def fault(topic: str, k: int, t: int, msg: Any) -> list[tuple[int, bytes]] | None:
        gone = topic == SCENE or (topic == topics.EVENTS.name and drop(json.loads(msg.data)))
        return [] if gone else None

    return fault


def test_a_staged_session_without_stage_events_says_so(staged: Path, tmp_path: Path) -> None:
    stage_events = _without_events(lambda event: event["kind"].startswith("stage_"))
    old = rewrite(staged, tmp_path / "old.mcap", stage_events)  # an older recorder's session
    report = check([old], FAST)
    assert _stage_findings(report) == [
        (
            "no_stage_events",
            None,
            "the task has 3 stages but the session has no stage events (recorded before `record` tracked "
            "stages): its demos' stages are not judged",
            False,
        )
    ]
    assert _lines(report) == [f"stages of {old.name} {HEAD} no stage events in its 3 demos: not judged"]


def test_a_task_without_stages_is_checked_as_before(staged: Path, report: CheckReport, tmp_path: Path) -> None:
    def unstaged(name: str, values: dict[str, str]) -> dict[str, str]:
        if "task_spec" not in values:
            return values
        spec = json.loads(values["task_spec"])
        spec.pop("stage")
        return {**values, "task_spec": json.dumps(spec)}

    plain = check([rewrite(staged, tmp_path / "plain.mcap", lambda *_: None, unstaged)], FAST).inputs[0]
    assert plain.stages is None and "stages" not in CheckReport([plain], FAST).to_dict()["inputs"][0]
    # the findings and demo rows are the staged file's, less what the stages added, and with the [goal]'s test
    # at each demo's end, which a staged task leaves to its stages (these demos end at lift, below the view)
    (r,) = report.inputs
    goal = [f for f in plain.findings if f.check == "goal_not_reached"]
    assert [f.demo for f in goal] == [0, 1, 2] and not any(f.check == "goal_not_reached" for f in r.findings)
    assert [f for f in plain.findings if f not in goal] == [f for f in r.findings if f.check not in STAGE_CHECKS]
    flags = [[*(x for x in row["flags"] if x not in STAGE_CHECKS), "goal_not_reached"] for row in r.demos]
    assert plain.demos == [
        {k: v for k, v in row.items() if k != "stages"} | {"flags": f} for row, f in zip(r.demos, flags, strict=True)
    ]


def test_the_teacher_s_discards_at_a_stage_s_time_limit_count_as_dropped(recorded: Path) -> None:
    report = check([recorded], FAST)
    (r,) = report.inputs
    assert _stage_findings(report) == [
        ("low_stage_success", None, "0 of 3 demos reached every stage (0%), below 95%", False)
    ]
    assert r.stages is not None and (r.stages["dropped"], r.stages["kept"]) == (3, 0)
    assert [row["status"] for row in r.demos] == ["dropped"] * 3
    assert [row["stages"]["stopped_at"] for row in r.demos] == ["lift"] * 3
