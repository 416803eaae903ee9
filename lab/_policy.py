"""The policy as the lab deploys it: an image-to-twist function (`robot.PolicyFn`) that also says where it came
from (`meta`: the checkpoint's shard and epoch), as the trainer's `Policy` does."""

from __future__ import annotations

from typing import Any, Protocol

from demotape.robot import PolicyFn

from .config import DeployConfig


class DeployedPolicy(PolicyFn, Protocol):
    """A `PolicyFn` with the checkpoint's metadata (`shard`, `epoch`, ...)."""

    meta: dict[str, Any]


def policy_info(config: DeployConfig, policy: DeployedPolicy) -> dict[str, Any]:
    """The `policy` entry of a deploy session's metadata."""
    return {
        "path": str(config.policy),
        "shard": policy.meta.get("shard"),
        "epoch": policy.meta.get("epoch"),
        "runtime": getattr(policy, "runtime", config.runtime),  # any callable with .meta may drive a trial
    }
