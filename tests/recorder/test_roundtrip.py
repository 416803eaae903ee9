"""A recorded session reads back, every topic decoded, with independent readers: mcap, rosbags, Rerun."""

from __future__ import annotations

import json
from collections import Counter
from itertools import pairwise
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as BagReader

from demotape.recorder import RecordResult, topics
from demotape.recorder.ros2 import deserialize

EXPECTED_TOPICS = {t.name: t.msgtype for t in topics.SIM_TELEOP_TOPICS}
PER_TICK = [t.name for t in topics.SIM_TELEOP_TOPICS if t not in (topics.RECORDING, topics.TARGET_POSE, topics.EVENTS)]


def _stamp(msg: object) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec  # type: ignore[attr-defined]


def test_mcap_library_decodes_every_message(session: RecordResult) -> None:
    counts: Counter[str] = Counter()
    with open(session.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()} == EXPECTED_TOPICS
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        assert reader.get_header().profile == "ros2"
        for _, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if hasattr(decoded, "header"):
                assert _stamp(decoded) == message.log_time == message.publish_time
    assert summary.statistics.message_count == sum(counts.values())
    for topic in PER_TICK:
        assert counts[topic] == session.frames == 1200


def test_rosbags_reads_the_bare_mcap_and_decodes_every_topic(session: RecordResult) -> None:
    counts: Counter[str] = Counter()
    with BagReader(session.path) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == EXPECTED_TOPICS
        for conn, timestamp, raw in reader.messages():
            msg = deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
            if hasattr(msg, "header"):
                assert _stamp(msg) == timestamp
    assert all(counts[t] == session.frames for t in PER_TICK)


def test_camera_is_30hz_jpeg_with_one_image_per_tick(session: RecordResult) -> None:
    stamps, sizes = [], set()
    with BagReader(session.path) as reader:
        conns = [c for c in reader.connections if c.topic == topics.IMAGE.name]
        for i, (conn, t, raw) in enumerate(reader.messages(connections=conns)):
            stamps.append(t)
            if i % 100 == 0:
                msg = deserialize(raw, conn.msgtype)
                assert msg.format == "jpeg"
                assert bytes(msg.data[:2]) == b"\xff\xd8"
                sizes.add(cv2.imdecode(np.asarray(msg.data), cv2.IMREAD_COLOR).shape)
    assert sizes == {(224, 224, 3)}
    gaps = np.diff(stamps)
    assert set(gaps) <= {33_333_333, 33_333_334}
    assert len(stamps) == session.frames


def test_record_button_marks_several_demos(session: RecordResult) -> None:
    values = []
    with BagReader(session.path) as reader:
        conns = [c for c in reader.connections if c.topic == topics.RECORDING.name]
        for conn, t, raw in reader.messages(connections=conns):
            values.append((t, deserialize(raw, conn.msgtype).data))
    states = [v for _, v in values]
    presses = int(states[0]) + sum(1 for a, b in pairwise(states) if b and not a)
    assert presses == session.demos >= 2
    assert max(np.diff([t for t, _ in values])) <= 1_000_000_000  # at least 1 Hz


def test_session_metadata_and_world_attachment(session: RecordResult) -> None:
    with open(session.path, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
    s = meta["demotape.session"]
    assert s["format_version"] == "2"
    assert s["kind"] == "teleop" and s["task"] == "cup" and s["robot"] == "sim:ur5e"
    assert len(s["session_id"]) == 32 and s["session_id"][:8] in session.path.name
    assert s["started_at"].endswith("Z")
    assert (s["camera_width"], s["camera_height"], s["seed"]) == ("224", "224", "1")
    assert json.loads(s["rates"])["camera_hz"] == 30.0
    workspace = json.loads(s["safety_workspace"])
    assert workspace["combine"] == "intersection" and workspace["sphere"]
    assert meta["demotape.summary"]["ended"] == "complete"
    assert int(meta["demotape.summary"]["frames"]) == session.frames
    (world,) = attachments
    assert world.name == "world.xml" and world.media_type == "application/xml"
    model = mujoco.MjModel.from_xml_string(world.data.decode())
    assert model.njnt == 6


def test_rerun_loads_images_as_encoded_image(session: RecordResult) -> None:
    from rerun.chunk import McapReader

    rows: Counter[str] = Counter()
    columns: dict[str, set[str]] = {}
    for chunk in McapReader(session.path).stream().to_chunks():
        batch = chunk.to_record_batch()
        columns.setdefault(chunk.entity_path, set()).update(batch.schema.names)
        if "EncodedImage:blob" in batch.schema.names:
            rows[chunk.entity_path] += batch.column("EncodedImage:blob").drop_null().__len__()
    assert "EncodedImage:blob" in columns[topics.IMAGE.name]
    assert rows[topics.IMAGE.name] == session.frames
    assert "InstancePoses3D:translations" in columns[topics.EE_POSE.name]


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_every_compression_round_trips(record: object, compression: str) -> None:
    result = record(minutes=0.05, compression=compression)  # type: ignore[operator]
    with open(result.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        n = sum(1 for _ in reader.iter_decoded_messages(topics=[topics.IMAGE.name]))
    assert n == result.frames == 90


def test_never_overwrites_and_leaves_no_part_file(session: RecordResult) -> None:
    assert not Path(str(session.path) + ".part").exists()
    from demotape.recorder import RecorderError, SessionWriter

    with pytest.raises(RecorderError, match="refusing to overwrite"):
        SessionWriter(session.path, topics.TELEOP_TOPICS)
