"""The UR's TCP wrench as the wrist force/torque sensor, against the fake controller: turned into the TCP frame
(the torque about the TCP), zeroed at session start, sampled at 125 Hz with the controller's stamps, recorded on
/wrench, and the loop's force limit backing the arm off a table it presses; a UR that gives no wrench is one
line and no file."""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from demotape.cli import main
from demotape.recorder import LoopConfig
from demotape.recorder import topics as T
from demotape.recorder.info import inspect_mcap
from demotape.recorder.plan import SessionPlan
from demotape.robot import Command, Observation, OpenCVCamera, RobotError, RtdeLink, Twist, UrRobot, Workspace
from demotape.robot.geometry import rotvec_to_matrix
from demotape.robot.hardware.wrench import WrenchConfig, tool_wrench
from demotape.robot.safety import ForceLimit

from .conftest import ur_config
from .fake_rtde import FakeController
from .test_ur import messages, twists

ON = WrenchConfig(enabled=True)
# Everything the arm reaches is inside: the safety term is zero, so what the loop applies is the command or the
# force limit's retreat alone.
OPEN_SPACE = {"sphere": [{"center": [0.0, 0.0, 0.0], "radius": 3.0}]}


@pytest.fixture
def wrench_ur(video: Callable[..., Path]) -> Iterator[Callable[..., UrRobot]]:
    """Factory: wrench_ur(fake, wrench=ON, **UrConfig overrides) -> a UrRobot with the wrench on that fake."""
    opened: list[UrRobot] = []

    def _open(fake: FakeController, wrench: WrenchConfig = ON, **overrides: object) -> UrRobot:
        config = ur_config(video(300), wrench=wrench, **overrides)
        robot = UrRobot(config, OpenCVCamera(config.camera), link=RtdeLink(*fake.interfaces()))
        opened.append(robot)
        return robot

    yield _open
    for robot in opened:
        robot.close()


def test_the_base_frame_wrench_is_turned_into_the_tcp_frame() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        pose = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 1.0, 3)])
        base = rng.normal(0, 10, 6)
        rot = rotvec_to_matrix(pose[3:])
        got = tool_wrench(base, pose, (0.0, 0.0, 0.031, 0.0, 0.0, 0.0))
        assert np.allclose(got, np.concatenate([rot.T @ base[:3], rot.T @ base[3:]]))
    # The contract's sign: the table pushing up on a tool that looks straight down reads a negative fz.
    down = (0.4, 0.0, 0.2, np.pi, 0.0, 0.0)  # TCP z along the base's -z
    assert np.allclose(tool_wrench((0, 0, 10.0, 0, 0, 0), down, (0,) * 6), (0, 0, -10.0, 0, 0, 0))


def test_a_torque_about_the_flange_is_moved_to_the_tcp() -> None:
    # A 5 N push along the base's x on the TCP, 10 cm out along the flange's z, looking down: about the
    # flange that is a torque of |r x f| = 0.5 N m; about the TCP, none.
    offset = (0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
    down = (0.4, 0.0, 0.2, np.pi, 0.0, 0.0)
    r = np.array([0.0, 0.0, -0.1])  # TCP minus flange, base frame
    about_flange = np.concatenate([[5.0, 0, 0], np.cross(r, [5.0, 0, 0])])
    assert np.allclose(tool_wrench(about_flange, down, offset, "flange"), (5.0, 0, 0, 0, 0, 0), atol=1e-12)
    assert np.linalg.norm(tool_wrench(about_flange, down, offset, "tcp")[3:]) == pytest.approx(0.5)


def test_the_wrench_is_zeroed_at_start_and_sampled_at_125_hz_with_controller_stamps(
    wrench_ur: Callable[..., UrRobot],
) -> None:
    fake = FakeController()
    fake.force_bias = np.array([3.0, -2.0, 7.0, 0.1, 0.05, 0.0])  # a payload error: zeroed away at start
    robot = wrench_ur(fake)
    assert robot.has_wrench and robot.wrench_spec is not None
    assert np.allclose(robot.wrench_spec.zero, tool_wrench(fake.force_bias, fake.tcp_pose(), fake.tcp))
    observed = [robot.observe() for _ in range(45)]
    samples = [s for obs in observed for s in obs.wrench]
    stamps = np.array([s.stamp_ns for s in samples])
    assert np.all(np.diff(stamps) > 0)
    assert np.allclose([s.wrench for s in samples], 0.0, atol=1e-9)  # at rest, nothing touching
    # Each observation holds the samples since the previous one, none from the future.
    got = [obs.wrench for obs in observed if obs.wrench]
    assert all(a[-1].stamp_ns < b[0].stamp_ns for a, b in itertools.pairwise(got)) and len(got) > 30
    span_s = (stamps[-1] - stamps[0]) / 1e9
    # A 125 Hz poll; a loaded host misses some, never doubles one (each is a new controller reading).
    spacing = np.diff(stamps) / 1e9
    assert np.median(spacing) == pytest.approx(1 / 125, rel=0.25) and spacing.min() >= 0.25 / 125
    assert len(samples) >= 0.6 * 125 * span_s and span_s > 1.0
    # A push after the zero reads in the TCP frame: +x base, the camera looking down-ish.
    fake.force_bias = fake.force_bias + np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    robot.observe()
    pushed = robot.observe().wrench[-1].wrench
    rot = rotvec_to_matrix(np.asarray(fake.tcp_pose())[3:])
    assert np.allclose(pushed.force, rot.T @ [0, 0, 10.0], atol=1e-6)


def test_a_controller_reporting_about_the_flange_reads_no_torque_for_a_push_on_the_tcp(
    wrench_ur: Callable[..., UrRobot],
) -> None:
    readings = {}
    for reference in ("flange", "tcp"):
        fake = FakeController()
        fake.force_point = "flange"
        robot = wrench_ur(fake, WrenchConfig(enabled=True, reference=reference))
        robot.observe()
        fake.force_bias = np.array([0.0, 8.0, 0.0, 0.0, 0.0, 0.0])  # applied at the TCP, 31 mm out
        robot.observe()
        readings[reference] = robot.observe().wrench[-1].wrench
        robot.close()
    assert np.linalg.norm(readings["flange"].torque) < 1e-6
    assert np.linalg.norm(readings["tcp"].torque) == pytest.approx(0.031 * 8.0, rel=1e-3)


class Press:
    """Drives the camera along its optical axis (down onto the table) with the record button on, and notes at
    each tick whether the wrench samples it was shown pass the limit."""

    def __init__(self, limit: ForceLimit) -> None:
        self.limit = limit
        self.over: list[bool] = []  # each tick's: its samples pass the limit

    def act(self, obs: Observation) -> Command:
        self.over.append(self.limit.retreat(obs.wrench) is not None)
        return Command(teleop=Twist(0.0, 0.0, 0.06, 0.0, 0.0, 0.0), recording=True)


def test_pressing_on_the_table_trips_the_force_limit_and_the_arm_retreats(
    wrench_ur: Callable[..., UrRobot], tmp_path: Path
) -> None:
    fake = FakeController()
    robot = wrench_ur(fake)
    fake.table = (fake.tcp_pose()[2] - 0.01, 1500.0)  # a table 1 cm under the camera: 15 N per cm of press
    limit = ForceLimit(max_force=12.0, retreat_speed=0.04)
    workspace = Workspace.from_dict({**OPEN_SPACE, "force": limit.to_dict()})
    press = Press(limit)
    done = (
        SessionPlan.new(tmp_path, "teleop")
        .for_robot(robot, workspace)
        .run(
            robot,
            press,
            workspace,
            LoopConfig(75, max_image_age_s=10.0),  # no stale tick: the source sees each
        )
    )
    msgs = messages(done.path)
    applied, teleop = twists(msgs, T.ROBOT_TWIST.name), twists(msgs, T.TELEOP_TWIST.name)
    ticks = [t for t, _ in msgs[T.ROBOT_TWIST.name]]
    over = press.over
    assert len(over) == len(ticks) == 75 and sum(over) >= 2 and len(over) - sum(over) >= 10
    # A tick whose samples pass the limit applies the retreat alone: along the measured force (up, off the
    # table), at the retreat speed, the operator's command left out (and recorded as asked).
    for k, o in enumerate(over):
        assert np.allclose(teleop[k], (0, 0, 0.06, 0, 0, 0))
        assert np.allclose(applied[k], (0, 0, 0.06, 0, 0, 0)) != o
        if o:
            assert np.linalg.norm(applied[k, :3]) == pytest.approx(0.04, rel=1e-6) and applied[k, 2] < 0
    # The speedL sent: the retreat moved the TCP straight up in the base frame.
    ups = [np.array(xd) for _, xd in fake.speedl_sent() if xd[2] > 0.039]
    assert len(ups) == sum(over)
    assert all(np.allclose(xd[:3], (0, 0, 0.04), atol=2e-3) for xd in ups)
    # A force_limit event at each retreat's first tick.
    events = [(t, json.loads(m.data)) for t, m in msgs[T.EVENTS.name]]
    starts = [t for k, t in enumerate(ticks) if over[k] and not (k and over[k - 1])]
    assert [t for t, _ in events] == starts and {e["kind"] for _, e in events} == {"force_limit"}
    # Every sample recorded on /wrench, in tool0, as the metadata says.
    wrench = np.array([T.wrench_row(m) for _, m in msgs[T.WRENCH.name]])
    assert len(wrench) >= 0.6 * 125 * (75 / 30) and wrench[:, 2].min() < -12.0  # pressing reads -fz
    assert {m.header.frame_id for _, m in msgs[T.WRENCH.name]} == {"tool0"}
    info = inspect_mcap(done.path)
    assert info["sensors"]["wrench"]["samples"] == len(wrench)
    meta = json.loads(info["metadata"]["demotape.session"]["wrench"])
    assert meta["frame_id"] == "tool0" and meta["rate_hz"] == 125.0 and len(meta["zero"]) == 6


def test_a_wrench_that_stops_arriving_stops_the_arm(wrench_ur: Callable[..., UrRobot]) -> None:
    fake = FakeController()
    robot = wrench_ur(fake)
    robot.observe()
    assert robot.command(Twist(0.01, 0, 0, 0, 0, 0)) != Twist()

    def broken() -> list[float]:
        raise RuntimeError("RTDE receive: the variable actual_TCP_force is gone")

    robot.link.receive.getActualTCPForce = broken  # type: ignore[attr-defined]
    time.sleep(0.1)  # the sampler's next polls fail
    robot.observe()
    assert robot.command(Twist(0.01, 0, 0, 0, 0, 0)) == Twist()  # the force limit would be blind: stop
    (event,) = robot.poll_events()
    assert event.kind == "wrench_lost" and "actual_TCP_force" in event.message and "\n" not in event.message


class NoForce:
    """A receive interface without getActualTCPForce (an old ur_rtde, or one built without the variable)."""

    def __init__(self, receive: Any) -> None:
        self._receive = receive

    def __getattr__(self, name: str) -> Any:
        if name == "getActualTCPForce":
            raise AttributeError(name)
        return getattr(self._receive, name)


@pytest.mark.parametrize("case", ["cb3", "no_method", "nan"])
def test_a_ur_without_the_wrench_is_one_line_and_writes_nothing(
    case: str, video: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    fake = FakeController(polyscope="URSoftware 3.15.7.106331 (Mar 2022)" if case == "cb3" else "URSoftware 5.15")
    if case == "nan":
        fake.force_bias[2] = float("nan")
    control, receive, dash = fake.interfaces()
    link = RtdeLink(control, NoForce(receive) if case == "no_method" else receive, dash)
    monkeypatch.setattr("demotape.robot.hardware.ur.connect_rtde", lambda host: link)
    (tmp_path / "ws.toml").write_text("[[sphere]]\ncenter = [0.0, 0.0, 0.0]\nradius = 3.0\n")
    toml = tmp_path / "lab.toml"
    toml.write_text(
        f'[robot]\nhost = "fake-ur"\nworkspace = "ws.toml"\n[camera]\nsource = "{video(300)}"\nwidth = 64\n'
        "height = 48\n[wrench]\nenabled = true\n"
    )
    out = tmp_path / "rec"
    code = main(["teleop", "--robot", "ur", "--robot-config", str(toml), "--out", str(out), "--minutes", "0.05"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    expected = {"cb3": "CB3", "no_method": "no getActualTCPForce", "nan": "malformed TCP wrench"}[case]
    assert expected in err[0] and "fake-ur" in err[0]
    assert not out.exists() or not any(out.iterdir())
    with pytest.raises(RobotError, match=expected):
        UrRobot(ur_config(video(300), wrench=ON), OpenCVCamera(ur_config(video(300)).camera), link=link)


def test_every_call_the_wrench_makes_fits_the_installed_ur_rtde(video: Callable[..., Path]) -> None:
    from .test_rtde_contract import REAL, Spy, fits, signatures  # skips here where the wheel is missing

    log: set[tuple[str, str, int, frozenset[str]]] = set()
    control, receive, dash = FakeController().interfaces()
    config = ur_config(video(300), wrench=ON)
    with UrRobot(
        config, OpenCVCamera(config.camera), link=RtdeLink(control, Spy(receive, "receive", log), dash)
    ) as robot:
        for _ in range(5):
            robot.observe()
    assert ("receive", "getActualTCPForce") in {(i, n) for i, n, _, _ in log}
    for iface, name, n_args, kwargs in sorted(log):
        assert any(fits(sig, n_args, set(kwargs)) for sig in signatures(getattr(REAL[iface], name))), name
