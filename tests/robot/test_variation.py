"""Scene variation: a task's `[variation]` (bad values one line each), the tasks without it unchanged bit for bit,
real renders under changed light and camera, seeded draws that leave the teacher's other draws alone, and
distractors that never stand in the goal's view of the target."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import replace
from itertools import pairwise
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader

from demotape.dataset import Shard, SliceConfig, slice_sessions
from demotape.recorder import RecordConfig, record_session
from demotape.robot import (
    CameraFx,
    Distractor,
    Light,
    Scene,
    SimConfig,
    SimRobot,
    Surface,
    TaskError,
    load_task,
    scene_from_dict,
    task_from_dict,
)
from demotape.robot.task.load import builtin_text
from demotape.robot.task.scene_draw import blocks_view, draw_scene, object_footprints, view_lines
from demotape.robot.teacher import ScriptedTeacher
from tests._golden import TopicValues, first_difference, load_reference, save_reference, session_values

# Recorded with the code before scene variation (main at 2748244): every message but the images of a 12-second,
# 32-px, seed-0 session (tests/robot/golden/TASK.json.gz), with its world.xml's digest and the task's. A task without
# [variation] must record exactly these: topics, counts, stamps and strings exact, floats within FLOAT_TOL (a golden
# test pins values, not the last bit of a host's float arithmetic: tests/_golden.py, CONTRIBUTING.md).
# (The shelf's task digest changed when its far-3 start poses moved in from the arm's limits, when its goal said it
# is mirror-symmetric and when its crate came to move between every two demos, the mug's when its goal said so;
# their sessions did not: 12 seconds hold one demo, so nothing moves.)
GOLDEN_TASKS = ("cup", "mug", "shelf")
GOLDEN_DIR = Path(__file__).parent / "golden"
SMALL = SimConfig(camera_width=64, camera_height=64)


def _golden_session(name: str, out_dir: Path) -> tuple[Path, dict[str, str]]:
    """The golden session of a task, recorded now, and what it is: the task's digest and its world.xml's."""
    result = record_session(RecordConfig(out_dir=out_dir, minutes=0.2, camera_size=32, seed=0, task=name))
    with open(result.path, "rb") as f:
        world = next(a.data for a in make_reader(f).iter_attachments() if a.name == "world.xml")
    return result.path, {"task_digest": load_task(name).digest(), "world_sha256": hashlib.sha256(world).hexdigest()}


@pytest.mark.parametrize("name", GOLDEN_TASKS)
def test_a_task_without_variation_records_what_it_recorded_before(name: str, tmp_path: Path) -> None:
    task = load_task(name)
    assert task.variation is None and "variation" not in task.to_dict()
    path, about = _golden_session(name, tmp_path)
    reference = GOLDEN_DIR / f"{name}.json.gz"
    if os.environ.get("DEMOTAPE_GOLDEN_REFRESH") == "1":  # on purpose only: CONTRIBUTING.md, "Golden tests"
        save_reference(reference, session_values(path), **about)
        pytest.skip(f"wrote {reference}")
    expected_about, expected = load_reference(reference)
    assert about == expected_about
    assert first_difference(session_values(path), expected) is None
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert "/scene" not in {c.topic for c in reader.get_summary().channels.values()}
        meta = next(r.metadata for r in reader.iter_metadata() if r.name == "demotape.session")
    assert "variation" not in meta


def _nudged(values: dict[str, TopicValues], step: Callable[[float], float]) -> dict[str, TopicValues]:
    return {
        name: replace(topic, floats=[[step(x) for x in row] for row in topic.floats]) for name, topic in values.items()
    }


def test_a_golden_session_tolerates_another_hosts_last_bit_and_names_a_real_change() -> None:
    """What another CPU's SIMD kernels do to a session (one ulp on every float) passes; a change of 1e-6 in one
    value, far below anything a person would see but far above rounding, fails naming the topic and message."""
    _, reference = load_reference(GOLDEN_DIR / "cup.json.gz")
    assert first_difference(_nudged(reference, lambda x: math.nextafter(x, math.inf)), reference) is None
    assert first_difference(_nudged(reference, lambda x: x + 1e-6), reference) is not None
    moved = {**reference, "/robot/ee_pose": copy.deepcopy(reference["/robot/ee_pose"])}
    moved["/robot/ee_pose"].floats[100][1] += 1e-6
    found = first_difference(moved, reference)
    assert found is not None and found.startswith("/robot/ee_pose message 100 ") and "pose.position.y" in found, found
    assert "differs by 1e-06" in found
    twists = reference["/teleop/twist"]
    fewer = {**reference, "/teleop/twist": replace(twists, log_ns=twists.log_ns[:-1])}
    assert first_difference(fewer, reference) == "/teleop/twist: 359 messages, the reference has 360"


def test_cup_varied_is_the_cup_task_with_a_variation_table() -> None:
    cup, varied = load_task("cup").to_dict(), load_task("cup-varied").to_dict()
    variation = varied.pop("variation")
    # how it is taught: docs/results/varied
    assert varied.pop("recipe") == {"input_norm": "image", "down_input": True, "down_linear": True, "members": 2}
    # The cup is mirror-symmetric too, but says so only here, so that it trains as its committed study did.
    assert (varied["goal"].pop("mirror"), varied["goal"].pop("mirror_axis")) == (True, [1.0, 0.0, 0.0])
    for key in ("name", "description", "source"):
        cup.pop(key), varied.pop(key)
    assert cup == varied
    assert variation["light"]["scale"] == [0.4, 1.5] and variation["distractors"]["count"] == [0, 3]
    assert variation["camera"]["jpeg_quality"] == [50, 95]
    assert variation["redraw_s"] == 0.5  # a new scene every half second of a demo too: docs/results/varied


def test_a_variation_keeps_its_digest_through_the_stored_layout() -> None:
    task = load_task("cup-varied")
    again = task_from_dict(task.to_dict())
    assert again.variation == task.variation and again.digest() == task.digest() != load_task("cup").digest()


VARIED = builtin_text("cup-varied")


def _with(old: str, new: str) -> str:
    assert old in VARIED, old
    return VARIED.replace(old, new, 1)


BAD = [
    pytest.param(
        _with("scale = [0.4, 1.5]", "scale = [0.4, 3.0]"),
        "variation.light.scale = [0.4, 3.0]",
        "[0.05, 1.6]",
        id="light",
    ),
    pytest.param(_with("scale = [0.4, 1.5]", "scale = [1.5, 0.4]"), "variation.light.scale", "low <= high", id="order"),
    pytest.param(
        _with('"plain", "noise"]\nrgb = [[0.25', '"marble"]\nrgb = [[0.25'),
        "variation.table.textures",
        "checker, wood, plain, noise",
        id="texture",
    ),
    pytest.param(
        _with("count = [0, 3]", "count = [0, 30]"), "variation.distractors.count = [0, 30]", "[0, 8]", id="count"
    ),
    pytest.param(
        _with("count = [0, 3]", "count = [0, 3]\ncolour = 1"),
        "unknown key variation.distractors.colour",
        "valid keys",
        id="key",
    ),
    pytest.param(
        _with("jpeg_quality = [50, 95]", "jpeg_quality = [0, 95]"),
        "variation.camera.jpeg_quality",
        "[1, 100]",
        id="jpeg",
    ),
    pytest.param(
        _with("scale = [0.9, 1.2]", "scale = [0.9, 2.0]"), "variation.target.scale", "standoff slack", id="target-scale"
    ),
    pytest.param(
        _with("redraw_s = 0.5", "redraw_s = 0"),
        "variation.redraw_s = 0",
        "[0.01, 600] s",
        id="redraw",
    ),
    pytest.param(
        _with("rgb = [[0.05, 0.95], [0.05, 0.95], [0.05, 0.95]]\nscale", "rgb = [[0.05, 0.95], [0.05, 0.95]]\nscale"),
        "variation.target.rgb",
        "3 [low, high] ranges",
        id="rgb",
    ),
]


@pytest.mark.parametrize(("text", "names", "valid"), BAD)
def test_a_bad_variation_value_is_one_line_naming_file_key_and_range(
    text: str, names: str, valid: str, tmp_path: Path
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as err:
        load_task(path)
    (line,) = err.value.lines
    assert line.startswith(f"{path}: ") and names in line and valid in line


def test_a_bad_scene_value_is_one_line_each() -> None:
    with pytest.raises(TaskError) as err:
        scene_from_dict(
            {"light": {"scale": 5.0}, "table": {"texture": "marble", "rgb": [1, 1, 1]}, "camera": {"jpeg_quality": 0}},
            "c.toml: dim",
        )
    assert len(err.value.lines) == 3
    assert any("light.scale = 5.0" in line and "[0.05, 1.6]" in line for line in err.value.lines)
    scene = Scene(
        Light(0.5), Surface("wood", (0.5, 0.4, 0.3)), distractors=(Distractor("box", (0.05, 0.05, 0.05), (0.1, 0.1)),)
    )
    assert scene_from_dict(scene.to_dict()) == scene
    assert scene_from_dict(Scene().to_dict()) == Scene()


def _mean(sim: SimRobot, scene: Scene) -> float:
    sim.apply_scene(scene)
    return float(sim.render().mean())


def test_the_light_scale_changes_the_image_and_the_nominal_varied_render_is_the_tasks() -> None:
    with SimRobot(SMALL) as plain, SimRobot(SMALL, scene_slots=0) as sim:
        before = plain.render().astype(float)
        nominal = sim.render().astype(float)
        assert plain.scene is None and sim.scene == Scene()
        assert np.abs(nominal - before).mean() < 3.0  # the same look, within the render headroom's rounding
        dim, bright = _mean(sim, Scene(Light(scale=0.4))), _mean(sim, Scene(Light(scale=1.5)))
        assert dim < 0.5 * nominal.mean() and bright > 1.3 * nominal.mean()
        warm = sim.apply_scene(Scene(Light(temperature_k=3000.0))) or sim.render().mean(axis=(0, 1))
        assert warm[2] < 0.8 * nominal.mean(axis=(0, 1))[2] and abs(warm[0] - nominal.mean(axis=(0, 1))[0]) < 10


def test_the_camera_pipeline_is_seeded_and_does_what_it_says() -> None:
    with SimRobot(SMALL, scene_slots=0) as sim:
        sharp = sim.render().astype(float)
        noisy = Scene(camera=CameraFx(noise_sigma=0.05), seed=3)
        sim.apply_scene(noisy)
        a = sim.render()
        sim.apply_scene(noisy)
        assert np.array_equal(a, sim.render())  # the same seed, the same noise
        sim.apply_scene(Scene(camera=CameraFx(noise_sigma=0.05), seed=4))
        assert not np.array_equal(a, sim.render())
        assert 8 < np.abs(a - sharp).mean() < 16  # 5% of full scale, clipped at the ends
        sim.apply_scene(Scene(camera=CameraFx(blur_sigma_px=1.5)))
        blurred = sim.render().astype(float)
        assert np.abs(np.diff(blurred, axis=1)).mean() < 0.8 * np.abs(np.diff(sharp, axis=1)).mean()
        sim.apply_scene(Scene(camera=CameraFx(exposure=0.5)))
        assert abs(sim.render().mean() - 0.5 * sharp.mean()) < 2


def test_surfaces_target_and_distractors_change_what_the_camera_sees() -> None:
    with SimRobot(SMALL, scene_slots=2) as sim:
        nominal = sim.render().astype(float)
        for scene in (
            Scene(table=Surface("wood", (0.6, 0.45, 0.3))),
            Scene(table=Surface("noise", (0.4, 0.6, 0.4))),
            Scene(target_rgb=(0.1, 0.3, 0.9)),
            Scene(target_scale=1.2),
            Scene(distractors=(Distractor("cylinder", (0.04, 0.1), (0.12, 0.05), 0.0, (0.1, 0.8, 0.1)),)),
        ):
            sim.apply_scene(scene)
            assert np.abs(sim.render().astype(float) - nominal).mean() > 0.5, scene
        sim.apply_scene(Scene())
        assert np.abs(sim.render().astype(float) - nominal).mean() < 0.01  # and back


def test_seeded_scenes_repeat_and_leave_the_teachers_other_draws_alone() -> None:
    def run(task: str, seed: int) -> tuple[list[Scene | None], list[np.ndarray]]:
        with SimRobot(SMALL, task=load_task(task)) as sim:
            t = load_task(task)
            teacher = ScriptedTeacher(sim, t.workspace(), t.goal, t.teacher_config(), seed=seed)
            scenes, starts = [teacher.scene], [teacher._start_pos.copy()]
            for _ in range(5):
                teacher._begin_reposition()
                scenes.append(teacher.scene)
                starts.append(teacher._start_pos.copy())
        return scenes, starts

    scenes, starts = run("cup-varied", 7)
    again, _ = run("cup-varied", 7)
    other, _ = run("cup-varied", 8)
    plain_scenes, plain_starts = run("cup", 7)
    assert scenes == again and scenes != other and len(set(map(repr, scenes))) == len(scenes)
    assert plain_scenes == [None] * 6
    assert all(np.array_equal(a, b) for a, b in zip(starts, plain_starts, strict=True))


def test_distractors_never_occlude_the_goal_point_from_the_goal_pose() -> None:
    task = load_task("cup-varied")
    spec = task.variation
    assert spec is not None and spec.distractors is not None
    busy = type(spec)(
        distractors=type(spec.distractors)(
            count=(3, 3), size_m=(0.03, 0.06), height_m=(0.08, 0.2), distance_m=(0.05, 0.2)
        )
    )
    rng = np.random.default_rng(0)
    placed = 0
    with SimRobot(SMALL, task=task) as sim:
        m, d = sim.model, sim.data
        distractor_geoms = {g for g in range(m.ngeom) if (m.geom(g).name or "").startswith("distractor")}
        target_geoms = {g for g in range(m.ngeom) if (m.geom(g).name or "").startswith("cup_")}
        geom = np.zeros(1, dtype=np.int32)
        for k in range(60):
            cup = (rng.uniform(0.35, 0.58), rng.uniform(-0.2, 0.2))
            sim.place_target(cup)
            here = {o.name: sim.object_pose(o.name)[0] for o in task.objects}
            scene = draw_scene(busy, rng, task, (sim.target_position(), 0.0), object_footprints(task, here))
            sim.apply_scene(scene)
            placed += len(scene.distractors)
            eye = task.goal.aim(sim.target_position()) + 0.031 * np.array([0.0, 0.0, -1.0])
            point = sim.target_position() + np.array(task.goal.point)
            mujoco.mj_ray(m, d, eye, point - eye, None, 1, -1, geom)
            assert int(geom[0]) in target_geoms  # the ray sees the cup
            for end in [point] + [
                point + 0.04 * np.array([math.cos(a), math.sin(a), 0.0]) for a in np.linspace(0, 6.28, 8)
            ]:
                mujoco.mj_ray(m, d, eye, end - eye, None, 1, -1, geom)
                assert int(geom[0]) not in distractor_geoms, (k, scene.distractors)
        # The check can fail: a tall box right beside the rim is in the view, and the ray hits it.
        in_view = Distractor("box", (0.03, 0.03, 0.3), (0.05, 0.0))
        assert blocks_view(in_view, sim.target_position(), view_lines(task, sim.target_position(), 0.0))
        sim.apply_scene(Scene(distractors=(in_view,)))
        mujoco.mj_ray(m, d, eye, point + np.array([0.04, 0.0, 0.0]) - eye, None, 1, -1, geom)
        assert int(geom[0]) in distractor_geoms
    assert placed > 120  # most draws place all three, close to the cup


def test_a_varied_session_records_its_variation_and_every_scene_it_showed(tmp_path: Path) -> None:
    from demotape.recorder.ros2 import deserialize

    result = record_session(RecordConfig(out_dir=tmp_path, minutes=0.5, camera_size=32, seed=2, task="cup-varied"))
    with open(result.path, "rb") as f:
        reader = make_reader(f)
        meta = next(r.metadata for r in reader.iter_metadata() if r.name == "demotape.session")
        scenes = [(m.log_time, deserialize(m.data, s.name)) for s, _, m in reader.iter_messages(topics=["/scene"])]
        first = next(m.log_time for _, _, m in reader.iter_messages(topics=["/camera/image/compressed"]))
    assert json.loads(meta["variation"]) == load_task("cup-varied").variation.to_dict()  # type: ignore[union-attr]
    assert scenes[0][0] == first and len(scenes) >= result.demos
    shown = [scene_from_dict(json.loads(s.data)) for _, s in scenes]
    assert len({repr(s) for s in shown}) == len(shown)

    # Its shard knows what each demo saw: the scene in force at the demo's first frame, read here on its own.
    shard = slice_sessions(SliceConfig((result.path,), tmp_path / "shards", (1.0,), fps=30.0))[0]
    manifest = json.loads((shard.path / "manifest.json").read_text())
    rows = Shard(shard.path).table(["stamp_ns", "demo_index"]).to_pydict()
    firsts: dict[int, int] = {}
    for t, k in zip(rows["stamp_ns"], rows["demo_index"], strict=True):
        firsts[k] = min(t, firsts.get(k, t))

    def in_force(stamp: int) -> dict[str, object]:
        return dict(json.loads([s for t, s in scenes if t <= stamp][-1].data))

    expected = [
        {"session_id": meta["session_id"], "demo_index": k, "scene": in_force(firsts[k])} for k in sorted(firsts)
    ]
    assert manifest["scenes"] == expected and len(expected) >= 2
    assert len({json.dumps(e["scene"], sort_keys=True) for e in expected}) == len(expected)  # one scene per demo


def test_redraw_s_shows_a_new_scene_every_so_often_within_a_demo_and_keeps_it_in_the_spec(tmp_path: Path) -> None:
    from demotape.recorder.ros2 import deserialize

    path = tmp_path / "redraw.toml"
    path.write_text(_with("redraw_s = 0.5", "redraw_s = 1.0"))
    task = load_task(path)
    assert task.variation is not None and task.variation.redraw_s == 1.0
    again = task_from_dict(task.to_dict())
    assert again.variation == task.variation and again.digest() == task.digest() != load_task("cup-varied").digest()

    cfg = RecordConfig(out_dir=tmp_path, minutes=0.3, camera_size=32, seed=2, task=str(path))
    result = record_session(cfg)
    with open(result.path, "rb") as f:
        reader = make_reader(f)
        scenes = [m.log_time for _, _, m in reader.iter_messages(topics=["/scene"])]
        button = [
            (m.log_time, deserialize(m.data, s.name).data)
            for s, _, m in reader.iter_messages(topics=["/teleop/recording"])
        ]
    changes = [(t, on) for k, (t, on) in enumerate(button) if k == 0 or on != button[k - 1][1]]
    demos = [(t, changes[k + 1][0]) for k, (t, on) in enumerate(changes[:-1]) if on]
    assert demos, "the session has no whole demo"
    for start, end in demos:
        inside = [t for t in scenes if start < t < end]
        # one new scene each full second of the demo (the first is shown from the tick after the redraw)
        assert len(inside) == int((end - start) / 1e9 - 1e-6), (start, end, inside)
        assert all(round((b - a) / 1e9, 3) == 1.0 for a, b in pairwise(inside))
