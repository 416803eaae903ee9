"""`demotape view`: a session file (the player's view) or a deploy run's or a study's directory (the lab's)."""

from __future__ import annotations

from pathlib import Path

from demotape.player import view as view_session

from ._trials_view import view_dir
from .errors import LabError


def view(
    path: str | Path,
    policy_path: str | Path | None = None,
    save: str | Path | None = None,
    spawn: bool = False,
    serve: bool = False,
) -> Path | None:
    """Logs a session, a deploy run's directory or a study's directory to Rerun: saved to `save` (.rrd), or a
    spawned viewer, or a gRPC server.

    Args:
        path: a session MCAP, a deploy output directory (report.json and trial MCAPs) or an experiment
            directory (results.json).
        policy_path: a checkpoint whose twist is shown per frame (sessions only).
        save: the .rrd to write.
        spawn: open a viewer instead.
        serve: serve over gRPC instead.

    Returns:
        The .rrd path when saving.

    Raises:
        LabError: a directory that is neither a deploy run nor a study, or --policy with a directory.
        PlayerError: an unreadable session or policy, or an output that exists.
    """
    if not Path(path).is_dir():
        return view_session(path, policy_path=policy_path, save=save, spawn=spawn, serve=serve)
    if policy_path is not None:
        raise LabError("--policy applies to a session file, not a directory")
    return view_dir(Path(path), None if save is None else Path(save), spawn, serve)
