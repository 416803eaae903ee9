"""The Gymnasium env's errors, under the lab's `LabError`: a missing gymnasium, and an action refused."""

from __future__ import annotations

from ..errors import LabError

try:  # an optional extra: without it, the error is still raised (by nothing here) and caught as a LabError
    from gymnasium.error import InvalidAction as _InvalidAction
except ImportError:  # pragma: no cover - gymnasium is in the dev extras

    class _InvalidAction(Exception):  # type: ignore[no-redef]
        """Stands in for gymnasium.error.InvalidAction where gymnasium is missing."""


class GymMissingError(LabError, ImportError):
    """Raised where gymnasium is not installed: an ImportError too, so `import demotape.gym` fails as an
    import of a missing optional package does."""


class InvalidActionError(LabError, _InvalidAction, ValueError):
    """Raised by `step` for an action of the wrong shape, not finite, or outside the action space, naming the
    component and the bounds: gymnasium's own `InvalidAction` (and a ValueError), so a caller catches it as it
    would any Gymnasium env's."""
