"""The lab room's base error."""

from __future__ import annotations

from demotape.errors import DemotapeError


class LabError(DemotapeError):
    """Raised for a deployment, study or quickstart that cannot run: a bad config, pose file or policy, an
    unreachable start pose, an existing output, or a task that failed twice."""
