"""Reading a session back in tests with the independent mcap + mcap-ros2-support decoders."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def read_topics(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """topic -> [(log time [ns], decoded message)], in file order."""
    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with open(path, "rb") as f:
        for _, channel, message, decoded in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            out[channel.topic].append((message.log_time, decoded))
    return out
