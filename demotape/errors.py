"""The one root of every error demotape raises on purpose.

Each room has its own base error under it (`RobotError`, `RecorderError`, `DatasetError`, `TrainerError`,
`PlayerError`, `LabError`), so a caller may catch one room's errors or all of demotape's with one clause;
the CLI catches this root and prints one line (the chained cause too under `--debug`).
"""

from __future__ import annotations


class DemotapeError(Exception):
    """Raised for anything demotape cannot do with what it was given: a bad config, file, robot or state."""
