"""demotape: robot learning from demonstration, centred on MCAP recordings."""

from __future__ import annotations

from ._version import __version__

__all__ = ["__version__"]
