"""gymnasium, imported where the env needs it, or one line naming the extra that installs it."""

from __future__ import annotations

from types import ModuleType

from .errors import GymMissingError

GYM_MISSING = "demotape's Gymnasium envs need gymnasium: pip install 'demotape[gym]'"


def gymnasium() -> ModuleType:
    """The gymnasium module.

    Raises:
        GymMissingError: gymnasium is not installed.
    """
    try:
        import gymnasium
    except ImportError:
        raise GymMissingError(GYM_MISSING) from None
    return gymnasium
