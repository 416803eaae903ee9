"""`read_session`, the one session reader: a recorded session reads back as the independent ROS 2 decoders
(mcap-ros2-support) see it; crashed and foreign files read as far as they make sense."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from demotape.recorder import RecordConfig, RecorderError, SessionWriter, read_session, record_session, ros2, topics
from demotape.recorder.read import MAX_STAMP_NS, decode_messages
from demotape.robot import JointState, Pose, Twist
from demotape.robot.types import Wrench
from tests._mcap import read_topics

S0 = 1_000_000_000_000
PERIOD = round(1e9 / 30)
JPEG = b"\xff\xd8\xff\xe0" + b"\x00" * 16 + b"\xff\xd9"


def _mcap(path: Path, messages: list[tuple[str, str, int, bytes]], encoding: str = "cdr") -> Path:
    """A tiny ROS 2 MCAP of (topic, msgtype, log time, payload), one channel per (topic, type)."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("ros2", "test")
        w.add_metadata(topics.SESSION_METADATA, {"session_id": "c" * 32, "rates": '{"camera_hz": 30.0}'})
        ids: dict[tuple[str, str], int] = {}
        for topic, msgtype, t, data in messages:
            if (topic, msgtype) not in ids:
                schema = w.register_schema(msgtype, "ros2msg", ros2.schema_text(msgtype))
                ids[topic, msgtype] = w.register_channel(topic, encoding, schema)
            w.add_message(ids[topic, msgtype], t, data, t)
        w.finish()
    return path


def _twist(t: int, vx: float = 0.1, stamp: int | None = None) -> tuple[str, str, int, bytes]:
    data = ros2.twist_stamped(t if stamp is None else stamp, "tool0", Twist(vx))
    return (topics.TELEOP_TWIST.name, topics.TELEOP_TWIST.msgtype, t, data)


def _image(t: int, stamp: int | None = None) -> tuple[str, str, int, bytes]:
    data = ros2.compressed_image(t if stamp is None else stamp, "cam", JPEG)
    return (topics.IMAGE.name, topics.IMAGE.msgtype, t, data)


def test_a_recorded_session_reads_back_as_the_ros2_decoders_see_it(tmp_path: Path) -> None:
    result = record_session(RecordConfig(out_dir=tmp_path, minutes=0.1, camera_size=32, seed=0))
    rec = read_session(result.path)
    expected = read_topics(result.path)
    assert set(expected) <= set(rec.topics)
    for name, messages in expected.items():
        read = rec.topics[name]
        assert read.stamps.tolist() == read.file_stamps.tolist() == [t for t, _ in messages], name
        assert read.corrupt == read.unusable == read.late == 0 and read.foreign is None
        spec = topics.TOPICS[name]
        if spec.kind == "image":
            assert read.payloads == [bytes(m.data) for _, m in messages]
        elif spec.kind == "twist":
            v, w = zip(*((m.twist.linear, m.twist.angular) for _, m in messages), strict=True)
            assert read.values.tolist() == [[a.x, a.y, a.z, b.x, b.y, b.z] for a, b in zip(v, w, strict=True)]
        elif spec.kind == "pose":
            p, q = zip(*((m.pose.position, m.pose.orientation) for _, m in messages), strict=True)
            assert read.values.tolist() == [[a.x, a.y, a.z, b.x, b.y, b.z, b.w] for a, b in zip(p, q, strict=True)]
        elif spec.kind == "joints":
            assert read.values.tolist() == [list(m.position) for _, m in messages]
        elif spec.kind == "flag":
            assert read.values[:, 0].tolist() == [float(m.data) for _, m in messages]
        else:
            assert read.payloads == [m.data for _, m in messages]
    assert rec.state.complete and rec.is_session and rec.summary
    assert rec.metadata["rates"]["camera_hz"] == 30.0 and isinstance(rec.session["rates"], str)
    assert rec.log_span == (expected[topics.IMAGE.name][0][0], max(t for v in expected.values() for t, _ in v))
    log = rec.edit_log()
    assert log is not None and not log.edits and log.session_id == rec.session_id
    starts, ends = rec.demo_intervals(int(rec.topics[topics.IMAGE.name].stamps[-1]))
    assert len(starts) == len(ends) == result.demos and np.all(ends > starts)
    assert len(rec.topics[topics.IMAGE.name]) == result.frames


def test_a_crashed_part_file_reads_what_was_flushed(tmp_path: Path) -> None:
    writer = SessionWriter(
        tmp_path / "s.mcap", topics.SIM_TELEOP_TOPICS, {topics.SESSION_METADATA: {"session_id": "a"}}
    )
    for k in range(60):
        t = S0 + k * PERIOD
        writer.write(topics.IMAGE.name, t, ros2.compressed_image(t, "cam", JPEG))
        writer.write(topics.TELEOP_TWIST.name, t, ros2.twist_stamped(t, "tool0", Twist(0.01 * k)))
        writer.write(topics.EE_POSE.name, t, ros2.pose_stamped(t, "base", Pose(k, 0, 0, 0, 0, 0, 1)))
        if k == 30:
            writer.sync()
    crashed = tmp_path / "crashed.mcap.part"
    shutil.copy(writer.part_path, crashed)  # what a SIGKILL now leaves
    writer.close()
    rec = read_session(crashed)
    assert not rec.state.complete and rec.state.reason and rec.summary == {} and rec.session_id == "a"
    stamps = rec.topics[topics.IMAGE.name].stamps.tolist()
    assert 31 <= len(stamps) < 60 and stamps == [S0 + k * PERIOD for k in range(len(stamps))]
    twist = rec.topics[topics.TELEOP_TWIST.name].values[:, 0]
    assert len(twist) >= 31 and twist.tolist() == pytest.approx(0.01 * np.arange(len(twist)))
    assert len(rec.topics[topics.RECORDING.name]) == 0 and rec.demo_intervals(0)[0].tolist() == []


def test_a_foreign_type_on_a_known_name_is_skipped_and_named(tmp_path: Path) -> None:
    bare = ros2.serialize(
        ros2.typestore().types["geometry_msgs/msg/Twist"](
            ros2.typestore().types["geometry_msgs/msg/Vector3"](0.5, 0, 0),
            ros2.typestore().types["geometry_msgs/msg/Vector3"](0, 0, 0),
        ),
        "geometry_msgs/msg/Twist",
    )
    path = _mcap(
        tmp_path / "foreign.mcap",
        [
            _image(S0),
            (topics.EE_POSE.name, "geometry_msgs/msg/TwistStamped", S0, ros2.twist_stamped(S0, "x", Twist(1))),
            (topics.ROBOT_TWIST.name, "geometry_msgs/msg/Twist", S0, bare),
        ],
    )
    rec = read_session(path)
    pose = rec.topics[topics.EE_POSE.name]
    assert len(pose) == 0 and pose.foreign == "geometry_msgs/msg/TwistStamped (cdr)"
    assert rec.topics[topics.ROBOT_TWIST.name].values.tolist() == [[0.5, 0, 0, 0, 0, 0]]  # an accepted alternate
    assert rec.topics[topics.ROBOT_TWIST.name].stamps.tolist() == [S0]  # no header: the log time
    strict = read_session(path, (topics.ROBOT_TWIST._replace(accepts=()),)).topics[topics.ROBOT_TWIST.name]
    assert len(strict) == 0 and strict.foreign == "geometry_msgs/msg/Twist (cdr)"
    json_image = _mcap(tmp_path / "json.mcap", [_image(S0)], encoding="json")
    assert read_session(json_image).topics[topics.IMAGE.name].foreign == "sensor_msgs/msg/CompressedImage (json)"


@pytest.mark.parametrize("bad", ["skip", "keep", "raise"])
def test_a_corrupt_message_is_skipped_kept_or_raised(bad: str, tmp_path: Path) -> None:
    cut = _image(S0 + PERIOD)
    path = _mcap(tmp_path / "cut.mcap", [_image(S0), (*cut[:3], cut[3][:9]), _image(S0 + 2 * PERIOD), _twist(S0)])
    if bad == "raise":
        with pytest.raises(RecorderError, match="corrupt sensor_msgs/msg/CompressedImage message"):
            read_session(path, bad="raise")
        return
    image = read_session(path, bad=bad).topics[topics.IMAGE.name]  # type: ignore[arg-type]
    assert image.corrupt == 1
    if bad == "skip":
        assert image.stamps.tolist() == [S0, S0 + 2 * PERIOD] and image.payloads == [JPEG, JPEG]
    else:  # kept as a row without payload, at its log time
        assert image.stamps.tolist() == [S0, S0 + PERIOD, S0 + 2 * PERIOD] and image.payloads == [JPEG, None, JPEG]


def test_stamps_are_sorted_and_file_order_is_kept(tmp_path: Path) -> None:
    path = _mcap(tmp_path / "back.mcap", [_twist(S0, 0.0), _twist(S0 + 1, 1.0, stamp=S0 - 5), _twist(S0 + 2, 2.0)])
    twist = read_session(path, (topics.TELEOP_TWIST,)).topics[topics.TELEOP_TWIST.name]
    assert twist.file_stamps.tolist() == [S0, S0 - 5, S0 + 2]
    assert twist.stamps.tolist() == [S0 - 5, S0, S0 + 2] and twist.values[:, 0].tolist() == [1.0, 0.0, 2.0]


def test_a_log_time_past_int64_is_a_dropped_row_or_a_skipped_message(tmp_path: Path) -> None:
    late = 2**64 - 1
    path = _mcap(tmp_path / "late.mcap", [_image(S0), _image(late, stamp=0), _image(late - 1, stamp=S0 + 1)])
    image = read_session(path).topics[topics.IMAGE.name]
    assert image.stamps.tolist() == [S0, S0 + 1] and image.late == 1  # the header's stamp fits; the log time not
    skipped = read_session(path, (topics.IMAGE,), skip_late=True)
    assert skipped.topics[topics.IMAGE.name].stamps.tolist() == [S0] and skipped.late == 2
    assert skipped.log_span == (S0, late) and late > MAX_STAMP_NS


def test_topics_picked_by_type_are_kept_undecoded_until_read(tmp_path: Path) -> None:
    cmd = [("/cmd_vel", topics.TWIST_STAMPED, S0 + k, ros2.twist_stamped(S0 + k, "x", Twist(k))) for k in range(3)]
    path = _mcap(tmp_path / "bytype.mcap", [*cmd, _image(S0)])
    rec = read_session(path, (), by_type={topics.TWIST_STAMPED, topics.IMAGE.msgtype})
    assert rec.topics == {} and rec.types == {"/cmd_vel": topics.TWIST_STAMPED, topics.IMAGE.name: topics.IMAGE.msgtype}
    assert rec.last_log_time == {"/cmd_vel": S0 + 2, topics.IMAGE.name: S0}
    twist = rec.read("/cmd_vel", topics.TELEOP_TWIST)
    assert twist.spec.name == "/cmd_vel" and twist.values[:, 0].tolist() == [0.0, 1.0, 2.0]
    assert decode_messages(rec.raw["/cmd_vel"], topics.TELEOP_TWIST).values.tolist() == twist.values.tolist()


def test_every_registry_topic_decodes_what_the_writers_write() -> None:
    joints = JointState(("elbow_joint",), (0.0,), (0.0,))  # not six: no UR row
    written = {
        "image": (ros2.compressed_image(S0, "cam", JPEG), JPEG),
        "twist": (ros2.twist_stamped(S0, "tool0", Twist(1, 2, 3, 4, 5, 6)), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)),
        "pose": (ros2.pose_stamped(S0, "base", Pose(1, 2, 3, 0, 0, 0, 1)), (1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)),
        "joints": (ros2.joint_state(S0, joints), None),
        "flag": (ros2.bool_msg(True), (1.0,)),
        "text": (ros2.string_msg(json.dumps({"kind": "x"})), '{"kind": "x"}'),
        "wrench": (ros2.wrench_stamped(S0, "tool0", Wrench(1, 2, 3, 4, 5, 6)), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)),
        "gripper": (ros2.float64_msg(0.25), (0.25,)),
        "gripper_opening": (ros2.named_joint(S0, "gripper", 0.031), (0.031,)),
        "camera_info": (
            ros2.camera_info_msg(S0, "scene_optical", 320, 240, (200, 201, 160, 120)),
            (320, 240, 200, 201, 160, 120),
        ),
    }
    named = (topics.camera_image("scene"), topics.camera_info("scene"))
    assert [topics.resolve(s.name) for s in named] == list(named) and topics.camera_of(named[1].name) == "scene"
    for spec in (*topics.TOPICS.values(), *named):
        assert spec.decode is not None and spec.kind in written, spec.name
        data, value = written[spec.kind]
        decoded = spec.decode(ros2.deserialize(data, spec.msgtype))
        assert decoded == value, spec.name
        assert isinstance(decoded, bytes | str) or decoded is None or len(decoded) == len(spec.columns)
    assert set(topics.TOPICS) >= {s.name for s in (*topics.DEPLOY_TOPICS, *topics.SIM_TELEOP_TOPICS, topics.SCENE)}
