"""`slice` reads LeRobot v3.0 datasets: each episode a demo. The datasets LeRobot 0.7.1 wrote itself
(tests/data/lerobot/), demotape's own exports (the round trip), and broken copies that must be refused."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from demotape.cli import main
from demotape.dataset import DatasetError, ExportConfig, Shard, SliceConfig, export_lerobot, slice_sessions
from tests._lerobot import EXPECTED, IMAGES, VIDEO, broken

TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")
POSE = tuple(f"pose_{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw"))


def _slice(inputs: tuple[Path, ...], out: Path, **kwargs: object) -> tuple[Shard, list[str]]:
    warnings: list[str] = []
    (summary,) = slice_sessions(SliceConfig(inputs, out, (1000.0,), **kwargs), warn=warnings.append)  # type: ignore[arg-type]
    return Shard(summary.path, verify=True), warnings


def _demos(shard: Shard) -> list[np.ndarray]:
    """Row indices of each demo, in demo-clock order."""
    table = shard.table(["demo_index", "demo_clock_ns"])
    demo = table.column("demo_index").to_numpy()
    order = np.argsort(table.column("demo_clock_ns").to_numpy(), kind="stable")
    return [order[demo[order] == k] for k in dict.fromkeys(demo[order].tolist())]


def _column(shard: Shard, names: tuple[str, ...]) -> np.ndarray:
    table = shard.table(list(names))
    return np.stack([table.column(c).to_numpy() for c in names], axis=1)


@pytest.mark.parametrize("source", [VIDEO, IMAGES], ids=["video", "images"])
def test_a_dataset_lerobot_wrote_slices_into_its_episodes(source: Path, tmp_path: Path) -> None:
    shard, warnings = _slice((source,), tmp_path)
    assert warnings == []
    m = shard.manifest
    lengths = EXPECTED["lengths"]
    assert m["frames"] == sum(lengths) and len(m["split"]["train_demos"] + m["split"]["val_demos"]) == len(lengths)
    assert m["recorded_seconds"] == pytest.approx(sum(lengths) / EXPECTED["fps"], abs=1e-6)  # its episodes' seconds
    demos = _demos(shard)
    assert [len(d) for d in demos] == lengths
    twists, poses = _column(shard, TWIST), _column(shard, POSE)
    origin = np.array(shard.table(["origin"]).column("origin").to_pylist())
    images = shard.table(["image"]).column("image").to_pylist()
    for e, rows in enumerate(demos):
        assert np.abs(twists[rows] - np.array(EXPECTED["actions"][e])).max() < 1e-6
        assert np.abs(poses[rows] - np.array(EXPECTED["states"][e])).max() < 1e-6
        assert set(origin[rows]) == {"correction" if EXPECTED["intervention"][e] else "demo"}
        for k, row in enumerate(rows):
            rgb = cv2.imdecode(np.frombuffer(images[row], np.uint8), cv2.IMREAD_COLOR)[..., ::-1].astype(int)
            assert abs(np.median(rgb[..., 0]) - (20 * k) % 256) <= 4 and abs(np.median(rgb[..., 1]) - 80 * e) <= 4
            if source == IMAGES:  # lossless PNG: the 1-px line (4:2:0 video blurs it away) says which frame it is
                assert int(np.argmax(rgb[..., 2].mean(axis=0))) == (3 * k) % 48
    assert m["sources"][0]["kind"] == "lerobot" and m["sources"][0]["frames_used"] == sum(lengths)


def test_no_corrections_leaves_the_intervention_episodes_out(tmp_path: Path) -> None:
    shard, _ = _slice((VIDEO,), tmp_path, corrections=False)
    assert [len(d) for d in _demos(shard)] == [
        n for n, i in zip(EXPECTED["lengths"], EXPECTED["intervention"], strict=True) if not i
    ]


@pytest.fixture(scope="module")
def trips(
    shard: Path, session: object, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, tuple[Shard, Path, Shard]]:
    """name -> (shard, its export, the export sliced back): on the 30 Hz grid (video, images) and thinned."""
    out = tmp_path_factory.mktemp("trips")
    (thinned,) = slice_sessions(SliceConfig((session.path,), out / "thin", (1.0,), fps=15.5))  # type: ignore[attr-defined]
    made = {}
    for name, source, images in (("video", shard, False), ("images", shard, True), ("thinned", thinned.path, False)):
        export_lerobot(ExportConfig(source, out / name, "lerobot", images=images))
        back, _ = _slice((out / name,), out / f"{name}-back")
        made[name] = (Shard(source), out / name, back)
    return made


@pytest.mark.parametrize("name", ["video", "images", "thinned"])
def test_export_then_slice_gives_the_same_demos_seconds_and_rows(
    trips: dict[str, tuple[Shard, Path, Shard]], name: str
) -> None:
    original, exported, back = trips[name]
    record = json.loads((exported / "meta/demotape.json").read_text())
    fps = record["resampling"]["fps"]
    row = {s: i for i, s in enumerate(original.table(["stamp_ns"]).column("stamp_ns").to_pylist())}
    demos = _demos(back)
    assert (
        len(demos)
        == len(record["episodes"])
        == len(original.manifest["split"]["train_demos"]) + len(original.manifest["split"]["val_demos"])
    )
    twists, poses = _column(original, TWIST), _column(original, POSE)
    back_twists, back_poses = _column(back, TWIST), _column(back, POSE)
    old_images = original.table(["image"]).column("image").to_pylist()
    new_images = back.table(["image"]).column("image").to_pylist()
    for episode, rows in zip(record["episodes"], demos, strict=True):
        source = np.array([row[s] for s in episode["stamp_ns"]])
        assert len(rows) == len(source)
        assert np.array_equal(back_twists[rows], twists[source]) and np.array_equal(back_poses[rows], poses[source])
        for a, b in zip(source[::7], rows[::7], strict=True):
            if name == "images":
                assert new_images[b] == old_images[a]  # the JPEG bytes, untouched both ways
            else:
                old, new = (
                    cv2.imdecode(np.frombuffer(x, np.uint8), cv2.IMREAD_COLOR).astype(float)
                    for x in (old_images[a], new_images[b])
                )
                assert np.abs(old - new).mean() < 6  # within JPEG and video loss
    assert back.manifest["frames"] == record["resampling"]["frames"]
    assert back.manifest["recorded_seconds"] == pytest.approx(record["resampling"]["frames"] / fps, abs=1e-5)
    if name != "thinned":  # frames already on the grid: every row, and the same demo seconds
        assert back.manifest["frames"] == original.manifest["frames"]
        seconds = sum(len(d) for d in _demos(original)) / fps
        assert back.manifest["recorded_seconds"] == pytest.approx(seconds, abs=1e-5)
        assert original.manifest["recorded_seconds"] == pytest.approx(seconds, abs=0.05)


@pytest.mark.parametrize(
    ("kind", "needle"),
    [
        ("no_info", "is not a LeRobot v3.0 dataset: no meta/info.json"),
        ("v21", "is a LeRobot v2.1 dataset (meta/episodes.jsonl layout); convert it"),
        ("future", "codebase_version 'v4.0'; readable: v3.0"),
        ("no_action", "no feature 'action' for the twist; features: "),
        ("joint_action", "is not a twist named vx, vy, vz, wx, wy, wz; give --lerobot-action"),
        ("seven_d_action", "action is float32 of shape [7], not a 6-D twist"),
        ("truncated_parquet", "cannot read"),
        ("truncated_mp4", "truncated or not a video?"),
        ("no_mp4", "file-000.mp4 is missing"),
        ("timestamps_backwards", "episode 0's timestamps go backwards at frame 4"),
    ],
)
def test_a_broken_dataset_is_one_error_and_nothing_is_written(kind: str, needle: str, tmp_path: Path) -> None:
    source = broken(kind, tmp_path / "in")
    with pytest.raises(DatasetError) as err:
        _slice((source,), tmp_path / "out")
    assert needle in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "out").exists()


def test_a_mapping_says_which_components_are_the_twist(tmp_path: Path) -> None:
    source = broken("joint_action", tmp_path / "in")
    with pytest.raises(DatasetError, match="must pick 6 of action's 6 components"):
        _slice((source,), tmp_path / "a", lerobot_action="action:0,1,2,3,4,9")
    shard, _ = _slice((source,), tmp_path / "b", lerobot_action="action:5,4,3,2,1,0")
    rows = np.concatenate(_demos(shard))
    expected = np.concatenate([np.array(a) for a in EXPECTED["actions"]])[:, ::-1]
    assert np.abs(_column(shard, TWIST)[rows] - expected).max() < 1e-6
    with pytest.raises(DatasetError, match=r"no image or video feature 'observation\.images\.top'; cameras: "):
        _slice((source,), tmp_path / "c", lerobot_action="action", lerobot_image="observation.images.top")


def test_info_describes_a_lerobot_dataset(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["info", str(VIDEO), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["codebase_version"], info["fps"], info["episodes"], info["frames"]) == ("v3.0", 10, 3, 36)
    assert info["tasks"] == sorted(set(EXPECTED["tasks"])) and info["action"].startswith("a twist")
    assert info["features"]["observation.images.wrist"]["dtype"] == "video" and info["files"]["videos"] == 1
    assert main(["info", str(broken("joint_action", tmp_path / "j"))]) == 0
    assert "is not a twist named vx" in capsys.readouterr().out
