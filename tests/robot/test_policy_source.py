"""The policy as the loop's command source: a 6-float output is a twist, a 7-float one a twist and the gripper
command the loop hands to `robot.grip`; a non-finite output is a zero twist that leaves the gripper as it is."""

from __future__ import annotations

import numpy as np
import pytest

from demotape.robot import Command, JointState, Observation, PolicySource, Pose, Twist
from demotape.robot.takeover import TakeoverSource


def _observation() -> Observation:
    pose = Pose(0.45, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0)
    return Observation(0, np.zeros((8, 8, 3), np.uint8), pose, JointState((), (), ()))


class _Fixed:
    """A policy function that gives the same output for every image."""

    def __init__(self, out: list[float]) -> None:
        self.out = np.array(out)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return self.out


def test_a_six_float_policy_gives_a_twist_and_leaves_the_gripper_be() -> None:
    assert PolicySource(_Fixed([0.1, 0, 0, 0, 0, 0.2])).act(_observation()) == Command(policy=Twist(0.1, wz=0.2))


@pytest.mark.parametrize(("seventh", "gripper"), [(0.0, 0.0), (0.35, 0.35), (1.0, 1.0), (1.7, 1.0), (-0.3, 0.0)])
def test_a_seven_float_policy_gives_the_gripper_command_clipped_to_its_range(seventh: float, gripper: float) -> None:
    command = PolicySource(_Fixed([0.1, -0.05, 0, 0, 0, 0.2, seventh])).act(_observation())
    assert command == Command(policy=Twist(0.1, -0.05, wz=0.2), gripper=gripper)


@pytest.mark.parametrize("bad", [(0, float("nan")), (6, float("nan")), (6, float("inf")), (2, -float("inf"))])
def test_a_non_finite_output_is_a_zero_twist_that_leaves_the_gripper_be(bad: tuple[int, float]) -> None:
    out = [0.1, 0, 0, 0, 0, 0, 1.0]
    out[bad[0]] = bad[1]
    source = PolicySource(_Fixed(out))
    command = source.act(_observation())
    assert command == Command(policy=Twist()) and command.gripper is None
    assert source.nonfinite == 1


class _Operator:
    """An operator who drives while `takeover` is set, with a gripper command of its own (None: leaves it be)."""

    def __init__(self, gripper: float | None) -> None:
        self.gripper = gripper
        self.takeover = False

    def act(self, obs: Observation) -> Command:
        if self.takeover:
            return Command(Twist(vz=0.05), True, takeover=True, gripper=self.gripper)
        return Command()


@pytest.mark.parametrize("operator_gripper", [None, 0.0])
def test_takeover_gives_the_policys_gripper_command_until_the_operator_drives(operator_gripper: float | None) -> None:
    operator = _Operator(operator_gripper)
    source = TakeoverSource(PolicySource(_Fixed([0.1, 0, 0, 0, 0, 0, 0.9])), operator)
    assert source.act(_observation()) == Command(policy=Twist(0.1), gripper=0.9)
    operator.takeover = True
    taken = source.act(_observation())
    assert taken.takeover and taken.policy == Twist(0.1)
    assert taken.gripper == operator_gripper  # the operator's, or None: the gripper stays as it is
