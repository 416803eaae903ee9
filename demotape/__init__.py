"""demotape: robot learning from demonstration, centred on MCAP recordings."""

from __future__ import annotations

from ._version import __version__
from .errors import DemotapeError

__all__ = ["DemotapeError", "__version__"]
