"""Discarding the latest demo while recording: the discard button of a mapping, or a key in the terminal.

The demo stays in the file. `DiscardingSource` wraps the session's command source, counts demos the way the
file will (`demos.py`: the n-th off->on change of the record button is demo n), and on a discard marks the
latest demo dropped in the session's edits sidecar at once (`edits.record_discard`, atomic) and records a
`demo_discarded` event on /events.
"""

from __future__ import annotations

import os
import select
import sys
import threading
from pathlib import Path

from demotape.robot import Command, CommandSource, Event, Observation

from .edits import record_discard, sidecar_path

# Backspace (as diffusion_policy's recorder), Delete's ^H, and "d".
DISCARD_KEYS = (b"\x7f", b"\x08", b"d")


class KeyPresses:
    """Discard keys pressed in a terminal: a reader thread on `fd` (stdin), in cbreak mode while it is a TTY
    (restored on close).

    Args:
        fd: the file descriptor to read (default: stdin's).
        keys: the bytes that count as a discard.
    """

    def __init__(self, fd: int | None = None, keys: tuple[bytes, ...] = DISCARD_KEYS) -> None:
        self._fd = sys.stdin.fileno() if fd is None else fd
        self._keys = keys
        self._count = 0
        self._seen = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._saved = None
        if os.isatty(self._fd):
            import termios
            import tty

            self._saved = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)
        self._thread = threading.Thread(target=self._run, name="demotape-keys", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.1)
            if not ready:
                continue
            data = os.read(self._fd, 64)
            if not data:
                return  # end of input
            with self._lock:
                self._count += sum(data.count(k) for k in self._keys)

    def pressed(self) -> bool:
        """Whether a discard key was pressed since the last call."""
        with self._lock:
            new, self._seen = self._count > self._seen, self._count
        return new

    def close(self) -> None:
        """Stops reading and restores the terminal."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self._saved is not None:
            import termios

            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._saved = None


class DiscardingSource:
    """A command source whose operator can discard the latest demo (button or key).

    Args:
        source: the session's command source.
        session: the session file (its sidecar receives the drops).
        session_id: the session id the sidecar is keyed to.
        keys: a terminal's discard keys, or None.
    """

    def __init__(self, source: CommandSource, session: Path, session_id: str, keys: KeyPresses | None = None) -> None:
        self.source = source
        self.session = session
        self.session_id = session_id
        self.keys = keys
        self.demo = -1  # the latest demo started, as the file counts them
        self.discarded: list[int] = []
        self._on = False
        self._events: list[Event] = []

    def act(self, obs: Observation) -> Command:
        command = self.source.act(obs)
        if command.recording and not self._on:
            self.demo += 1
        self._on = command.recording
        key = self.keys is not None and self.keys.pressed()
        if command.discard or key:
            self._discard("discard button" if command.discard else "discard key")
        return command

    def _discard(self, by: str) -> None:
        if self.demo < 0:
            self._events.append(Event("discard_ignored", f"{by}: no demonstration to discard yet"))
        elif self.demo in self.discarded or not record_discard(self.session, self.session_id, self.demo, by):
            self._events.append(Event("discard_ignored", f"{by}: demo {self.demo} is already discarded"))
        else:
            self.discarded.append(self.demo)
            where = sidecar_path(self.session).name
            self._events.append(
                Event("demo_discarded", f"demo {self.demo} dropped by the {by} (kept in the file; {where})")
            )

    def poll_events(self) -> list[Event]:
        """The source's events, then the discards (the loop records them on /events)."""
        poll = getattr(self.source, "poll_events", None)
        out = list(poll()) if poll is not None else []
        out, self._events = out + self._events, []
        return out
