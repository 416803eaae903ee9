"""`replay` and `view --policy` of a chunk policy: each recorded tick's inputs gathered from the session's topics
(every camera, the pose, the gripper, the wrench history), the first action compared with the teacher's, the
whole chunk in the .rrd."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from demotape.dataset import SliceConfig, slice_sessions
from demotape.player import PlayerError, ReplayConfig, replay
from demotape.player.session import decode_rgb, load_session
from demotape.player.view import view
from demotape.trainer import Policy, PolicyInput, train
from tests._rrd import components, rows, verify
from tests.trainer._chunk_shard import write_chunk_session
from tests.trainer._tiny import tiny_config

K = 4


@pytest.fixture(scope="module")
def chunk_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(the toy chunk session, its shard, a one-epoch chunk policy of it: wrist and scene, pose and gripper
    opening, 3 ticks of wrench, K actions)."""
    tmp = tmp_path_factory.mktemp("chunk-replay")
    # The session's `cameras` metadata names the scene camera, as a recorded session's does (the player finds
    # the other cameras by it and by their camera_info topics, which the toy session has not).
    scene = {"name": "scene", "mount": "world", "position": [0.75, -0.4, 0.3], "optical_quat_xyzw": [0, 0, 0, 1]}
    cameras = json.dumps([{**scene, "width": 64, "height": 64, "fovy_deg": 60.0}])
    session = write_chunk_session(tmp / "chunk.mcap", frames=108, metadata={"cameras": cameras})
    (summary,) = slice_sessions(SliceConfig((session,), tmp, (1.0,), name="chunk"), warn=lambda line: None)
    train(tiny_config(summary.path, tmp / "run", epochs=1, policy="chunk", chunk=K, wrench_history=3, workers=0))
    return session, summary.path, tmp / "run" / "model.pt"


def _by_hand(session_path: Path, frame: int) -> PolicyInput:
    """The input of one recorded frame, gathered here from the file: its wrist and scene JPEGs, the pose and
    opening written with it, and the wrench written on the stamps of it and the two frames before."""
    s = load_session(session_path)
    stamp = s.image_stamps[frame]
    scene = s.cameras["scene"]
    (k,) = np.flatnonzero(scene.stamps == stamp)
    images = {"wrist": decode_rgb([s.images[frame]])[0], "scene": decode_rgb([scene.images[k]])[0]}
    assert s.ee_pose is not None and s.gripper_opening is not None and s.wrench is not None
    pose = s.ee_pose.values[np.flatnonzero(s.ee_pose.stamps == stamp)[0], :7]
    opening = float(s.gripper_opening.values[np.flatnonzero(s.gripper_opening.stamps == stamp)[0], 0])
    wrench = [
        s.wrench.values[np.flatnonzero(s.wrench.stamps == t)[0], :6] for t in s.image_stamps[frame - 2 : frame + 1]
    ]
    return PolicyInput(images, tuple(pose), opening, np.array(wrench))


def test_replay_of_a_chunk_policy_compares_its_first_action_and_logs_its_chunk(
    chunk_run: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    session, _, model = chunk_run
    result = replay(ReplayConfig((session,), model, tmp_path / "out"))
    report = result.report
    assert report["policy"]["family"] == "chunk" and report["policy"]["chunk"] == K
    assert report["policy"]["cameras"] == ["wrist", "scene"] and "policy/chunk" in report["compared"]
    frames = report["frames"]
    assert frames == 90  # 3 demos of 30 recorded frames
    verify(result.rrd_path)
    counts = rows(result.rrd_path)
    for axis in ("vx", "vy", "vz", "wx", "wy", "wz"):
        assert counts[f"/policy/chunk/{axis}"] == frames + 1  # a row per replayed frame, and the series' names
    logged = np.array(components(result.rrd_path, "/policy/chunk/vx")["Scalars:scalars"])
    assert logged.shape == (frames, K)
    policy = Policy.load(model)
    chunk = policy.act(_by_hand(session, 5))  # frame 5: demo 0's sixth
    np.testing.assert_allclose(logged[5], chunk[:, 0], rtol=1e-5, atol=1e-6)  # the whole chunk, by hand
    twists = json.loads(result.report_path.read_text())
    assert twists["frames"] == frames


def test_view_of_a_chunk_policy_logs_its_chunk_per_frame(chunk_run: tuple[Path, Path, Path], tmp_path: Path) -> None:
    session, _, model = chunk_run
    out = view(session, policy_path=model, save=tmp_path / "view.rrd", arm=False)
    assert out is not None
    verify(out)
    assert rows(out)["/policy/chunk/wz"] == 108 + 1  # every camera frame, and the series' names


def test_a_shard_replay_of_a_chunk_policy_is_refused(chunk_run: tuple[Path, Path, Path], tmp_path: Path) -> None:
    _, shard, model = chunk_run
    with pytest.raises(PlayerError, match="replay the recorded sessions instead"):
        replay(ReplayConfig((shard,), model, tmp_path / "out"))
