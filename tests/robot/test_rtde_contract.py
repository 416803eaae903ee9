"""The fake controller cannot drift from ur_rtde: every method UrRobot calls, with the arguments it passes,
fits the signature of the installed wheel's method (pybind11 writes it on the first line of __doc__), and
every method of the fake has the real one's parameters."""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from demotape.robot import OpenCVCamera, RtdeLink, Twist, UrRobot

from .conftest import ur_config
from .fake_rtde import FakeController, FakeDashboardClient, FakeRTDEControlInterface, FakeRTDEReceiveInterface

rtde_control = pytest.importorskip(
    "rtde_control", reason="the ur_rtde wheel (pip install 'demotape[ur]') cannot import"
)
rtde_receive = pytest.importorskip("rtde_receive", reason="the ur_rtde wheel cannot import")
dashboard_client = pytest.importorskip("dashboard_client", reason="the ur_rtde wheel cannot import")

REAL = {
    "control": rtde_control.RTDEControlInterface,
    "receive": rtde_receive.RTDEReceiveInterface,
    "dashboard": dashboard_client.DashboardClient,
}
FAKE = {"control": FakeRTDEControlInterface, "receive": FakeRTDEReceiveInterface, "dashboard": FakeDashboardClient}


def signatures(func: Any) -> list[list[tuple[str, bool]]]:
    """Each overload's parameters after self as (name, has_default), from a pybind11 docstring."""
    name = func.__name__
    out = []
    for line in (func.__doc__ or "").splitlines():
        m = re.match(rf"^(?:\d+\. )?{re.escape(name)}\((.*)\) -> ", line.strip())
        if m is None:
            continue
        params, depth, cur = [], 0, ""
        for ch in m.group(1) + ",":
            depth += ch in "[("
            depth -= ch in "])"
            if ch == "," and depth == 0:
                params.append(cur.strip())
                cur = ""
            else:
                cur += ch
        parsed = [(p.split(":")[0].strip(), "=" in p) for p in params if p]
        out.append([p for p in parsed if p[0] != "self"])
    assert out, f"no signature in the docstring of {name}"
    return out


def fits(sig: list[tuple[str, bool]], n_args: int, kwargs: set[str]) -> bool:
    names = [n for n, _ in sig]
    if n_args > len(sig) or kwargs - set(names[n_args:]):
        return False
    return all(has_default or i < n_args or name in kwargs for i, (name, has_default) in enumerate(sig))


class Spy:
    """Records every method called on an interface: (interface, name, positional count, keyword names)."""

    def __init__(self, target: Any, iface: str, log: set[tuple[str, str, int, frozenset[str]]]) -> None:
        self._target, self._iface, self._log = target, iface, log

    def __getattr__(self, name: str) -> Callable[..., Any]:
        method = getattr(self._target, name)

        def call(*args: Any, **kwargs: Any) -> Any:
            self._log.add((self._iface, name, len(args), frozenset(kwargs)))
            return method(*args, **kwargs)

        return call


def test_every_call_urrobot_makes_fits_the_installed_ur_rtde(video: Callable[..., Path]) -> None:
    log: set[tuple[str, str, int, frozenset[str]]] = set()
    for fault in ("protective_stop", "emergency_stop", "connection_lost", None):
        fake = FakeController()
        control, receive, dash = fake.interfaces()
        link = RtdeLink(Spy(control, "control", log), Spy(receive, "receive", log), Spy(dash, "dashboard", log))
        config = ur_config(video(300), payload_mass_kg=0.3, payload_cog=(0.0, 0.0, 0.02))
        with UrRobot(config, OpenCVCamera(config.camera), link=link) as robot:
            for k in range(4):
                robot.observe()
                if k == 2 and fault:
                    fake.inject(fault)
                robot.command(Twist(0.01, 0, 0, 0, 0, 0.05))
                robot.poll_events()
    called = {(iface, name) for iface, name, _, _ in log}
    assert {("control", "speedL"), ("control", "kickWatchdog"), ("control", "setWatchdog"), ("control", "setTcp"),
            ("control", "setPayload"), ("control", "speedStop"), ("control", "stopScript"),
            ("receive", "getActualTCPPose"), ("receive", "isProtectiveStopped")} <= called  # fmt: skip
    for iface, name, n_args, kwargs in sorted(log):
        real = getattr(REAL[iface], name, None)
        assert real is not None, f"ur_rtde's {REAL[iface].__name__} has no {name}"
        assert any(fits(sig, n_args, set(kwargs)) for sig in signatures(real)), (
            f"{iface}.{name} called with {n_args} positional and {sorted(kwargs)}; ur_rtde has {signatures(real)}"
        )


def test_connect_rtde_constructs_the_real_interfaces_as_they_are_declared() -> None:
    for cls in REAL.values():
        assert any(fits(sig, 1, set()) for sig in signatures(cls.__init__)), cls  # (hostname)
    assert any(fits(sig, 0, set()) for sig in signatures(REAL["dashboard"].connect))


@pytest.mark.parametrize("iface", sorted(FAKE))
def test_the_fake_has_the_real_parameters(iface: str) -> None:
    for name, method in inspect.getmembers(FAKE[iface], inspect.isfunction):
        if name.startswith("_"):
            continue
        real = getattr(REAL[iface], name, None)
        assert real is not None, f"the fake's {name} is not in ur_rtde's {REAL[iface].__name__}"
        params = list(inspect.signature(method).parameters.values())[1:]
        mine = [(p.name, p.default is not inspect.Parameter.empty) for p in params]
        assert mine in signatures(real), f"fake {iface}.{name}{mine} vs ur_rtde {signatures(real)}"
