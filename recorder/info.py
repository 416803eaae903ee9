"""`demotape info`: what an MCAP file holds. Works on any valid MCAP, not only demotape sessions."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema

from demotape.robot.task.rig import WRIST_CAMERA

from . import ros2
from ._scan import ScanState, scan
from .demos import demo_intervals
from .edits import load_edits, removed_intervals
from .errors import RecorderError
from .topics import (
    GRIPPER_COMMAND,
    GRIPPER_STATE,
    IMAGE,
    RECORDING,
    SESSION_METADATA,
    WRENCH,
    camera_image,
    camera_info,
    camera_of,
    flag_row,
)


def _button_stats(times: list[int], values: list[bool], end_ns: int) -> tuple[float, int]:
    """Recorded (button-on) seconds and the number of demos, from the button topic."""
    # MCAP log times are uint64: a foreign or corrupt file may use the top bit, which int64 cannot hold.
    t = np.asarray(times, dtype=np.uint64)
    order = np.argsort(t, kind="stable")
    starts, ends = demo_intervals(t[order], np.asarray(values, dtype=bool)[order], end_ns)
    return int(np.sum(ends - starts)) / 1e9, len(starts)


def _topic_stats(times: list[int]) -> dict[str, Any]:
    t = np.sort(np.asarray(times, dtype=np.uint64))
    span = (int(t[-1]) - int(t[0])) / 1e9 if len(t) > 1 else 0.0
    gaps = np.diff(t)
    return {
        "count": len(t),
        "rate_hz": (len(t) - 1) / span if span > 0 else None,
        "max_gap_s": float(gaps.max()) / 1e9 if len(gaps) else None,
        "first_ns": int(t[0]),
        "last_ns": int(t[-1]),
    }


def _button(data: bytes) -> bool | None:
    """A record button message's state, decoded as the registry decodes it (recorder/topics.py); None if corrupt."""
    try:
        return flag_row(ros2.deserialize(data, RECORDING.msgtype))[0] > 0.5
    except RecorderError:
        return None


def inspect_mcap(path: str | Path) -> dict[str, Any]:
    """Summarises an MCAP file by reading every record (no index needed).

    Returns:
        A JSON-able dict: duration_s, recorded_s and demos (None when the file has no record-button
        topic), topics (name -> count, rate_hz, max_gap_s, schema, message_encoding), metadata
        (name -> map), attachments, sensors (only in a file with sensors beyond the wrist camera: see
        `sensor_summary`), plus profile, library, chunks, compression, start_ns, end_ns,
        message_count and the file's integrity (complete, broke_at, reason).

    Raises:
        RecorderError: the file is missing, unreadable or not MCAP.
    """
    path = Path(path)
    state = ScanState()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    times: dict[int, list[int]] = defaultdict(list)
    metadata: dict[str, dict[str, str]] = {}
    attachments: list[dict[str, Any]] = []
    header: Header | None = None
    button_t: list[int] = []
    button_v: list[bool] = []
    button_channels: set[int] = set()
    try:
        for rec in scan(path, state):
            if isinstance(rec, Message):
                times[rec.channel_id].append(rec.log_time)
                if rec.channel_id in button_channels:
                    on = _button(rec.data)
                    if on is not None:  # a bad button message is skipped, not fatal
                        button_v.append(on)
                        button_t.append(rec.log_time)
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
                schema = schemas.get(rec.schema_id)
                if (
                    rec.topic == RECORDING.name
                    and rec.message_encoding == "cdr"
                    and (schema is not None and schema.name == RECORDING.msgtype)
                ):
                    button_channels.add(rec.id)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Metadata):
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                attachments.append({"name": rec.name, "media_type": rec.media_type, "size": len(rec.data)})
            elif isinstance(rec, Header):
                header = rec
    except FileNotFoundError:
        raise RecorderError(f"no such file: {path}") from None
    except IsADirectoryError:
        raise RecorderError(f"{path} is a directory, not an MCAP file") from None
    except PermissionError:
        raise RecorderError(f"cannot read {path}: permission denied") from None
    if header is None:
        raise RecorderError(f"{path} is not a readable MCAP file: {state.reason}")
    info = _summarise(path, state, header, schemas, channels, times, metadata, attachments, button_t, button_v)
    return _with_edits(info, path, button_t, button_v)


def _declared(session: dict[str, str], key: str) -> Any:
    """A JSON metadata key's value (None where absent or not JSON)."""
    try:
        return json.loads(session[key])
    except (KeyError, ValueError):
        return None


def sensor_summary(topics: dict[str, Any], session: dict[str, str]) -> dict[str, Any] | None:
    """The sensors of a file with more than the wrist camera (docs/format.md, "Sensors beyond the wrist camera"):
    each camera's frames (the wrist camera's too) with their rate and the rate the metadata declares, the wrist
    wrench's samples and rate, the gripper's command and opening messages. None for a file with none of them.

    Args:
        topics: `inspect_mcap`'s per-topic counts and rates.
        session: the `demotape.session` metadata ({} for another writer's file).
    """
    named = sorted({c for t in topics if (c := camera_of(t)) is not None})
    if (
        not named
        and WRENCH.name not in topics
        and GRIPPER_STATE.name not in topics
        and GRIPPER_COMMAND.name not in topics
    ):
        return None
    rates = _declared(session, "rates") or {}
    declared: dict[str, Any] = {
        str(c.get("name")): c.get("rate_hz") for c in _declared(session, "cameras") or [] if isinstance(c, dict)
    }
    cameras: dict[str, Any] = {}
    for name, image, info in [
        (WRIST_CAMERA, IMAGE.name, None),
        *((n, camera_image(n).name, camera_info(n).name) for n in named),
    ]:
        if image not in topics:
            continue
        t = topics[image]
        cameras[name] = {
            "topic": image,
            "frames": t["count"],
            "rate_hz": t["rate_hz"],
            "declared_hz": rates.get("camera_hz") if info is None else declared.get(name),
            "max_gap_s": t["max_gap_s"],
            **({} if info is None else {"camera_info": topics.get(info, {}).get("count", 0)}),
        }
    out: dict[str, Any] = {"cameras": cameras}
    if WRENCH.name in topics:
        t, spec = topics[WRENCH.name], _declared(session, "wrench") or {}
        out["wrench"] = {
            "topic": WRENCH.name,
            "samples": t["count"],
            "rate_hz": t["rate_hz"],
            "declared_hz": spec.get("rate_hz"),
            "max_gap_s": t["max_gap_s"],
        }
    grip = {
        part: {"topic": spec.name, "count": topics[spec.name]["count"], "rate_hz": topics[spec.name]["rate_hz"]}
        for part, spec in (("command", GRIPPER_COMMAND), ("state", GRIPPER_STATE))
        if spec.name in topics
    }
    if grip:
        out["gripper"] = grip
    return out


def _with_edits(info: dict[str, Any], path: Path, times: list[int], values: list[bool]) -> dict[str, Any]:
    """Applies a session's edits (its sidecar) to `demos` and `recorded_s`; keeps the recorded counts beside."""
    info.update(demos_as_recorded=info["demos"], recorded_s_as_recorded=info["recorded_s"], edits=None)
    session_id = info["metadata"].get(SESSION_METADATA, {}).get("session_id")
    if not session_id or info["demos"] is None:
        return info
    log = load_edits(path, session_id)
    state = log.state()
    if not log.edits:
        return info
    t = np.asarray(times, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    starts, ends = demo_intervals(t[order], np.asarray(values, dtype=bool)[order], int(info["end_ns"]))
    a, b = removed_intervals(starts, ends, state)
    info["recorded_s"] = float(info["recorded_s"]) - int(np.sum(b - a)) / 1e9
    info["demos"] = len(starts) - len([d for d in state.dropped if d < len(starts)])
    info["edits"] = {"sidecar": str(log.path), "entries": len(log.edits), **state.to_dict()}
    return info


def _summarise(
    path: Path,
    state: ScanState,
    header: Header,
    schemas: dict[int, Schema],
    channels: dict[int, Channel],
    times: dict[int, list[int]],
    metadata: dict[str, dict[str, str]],
    attachments: list[dict[str, Any]],
    button_t: list[int],
    button_v: list[bool],
) -> dict[str, Any]:
    topics: dict[str, Any] = {}
    by_topic: dict[str, list[int]] = defaultdict(list)
    for cid, ch in channels.items():
        by_topic[ch.topic].extend(times.get(cid, []))
    for topic in sorted(by_topic):
        cids = [cid for cid, ch in channels.items() if ch.topic == topic]
        ch = channels[cids[0]]
        schema = schemas.get(ch.schema_id)
        entry: dict[str, Any] = {"count": 0, "rate_hz": None, "max_gap_s": None}
        if by_topic[topic]:
            entry = _topic_stats(by_topic[topic])
        entry["schema"] = schema.name if schema is not None else None
        entry["message_encoding"] = ch.message_encoding
        topics[topic] = entry
    all_first = [t["first_ns"] for t in topics.values() if t["count"]]
    all_last = [t["last_ns"] for t in topics.values() if t["count"]]
    start = min(all_first) if all_first else None
    end = max(all_last) if all_last else None
    recorded_s: float | None = None
    demos: int | None = None
    if button_t and end is not None:
        recorded_s, demos = _button_stats(button_t, button_v, end)
    return {
        "file": str(path),
        "size_bytes": path.stat().st_size,
        "profile": header.profile,
        "library": header.library,
        "complete": state.complete,
        "broke_at": state.broke_at,
        "reason": state.reason,
        "chunks": state.chunks,
        "compression": sorted(state.compression),
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) / 1e9 if start is not None and end is not None else 0.0,
        "recorded_s": recorded_s,
        "demos": demos,
        "message_count": sum(t["count"] for t in topics.values()),
        "topics": topics,
        "metadata": metadata,
        "attachments": attachments,
        **_sensors_key(topics, metadata),
    }


def _sensors_key(topics: dict[str, Any], metadata: dict[str, dict[str, str]]) -> dict[str, Any]:
    """{"sensors": ...} for a file with sensors beyond the wrist camera, else {} (today's files read as before)."""
    sensors = sensor_summary(topics, metadata.get(SESSION_METADATA, {}))
    return {} if sensors is None else {"sensors": sensors}
