"""The rules of `demotape check`, one function each, on a `CheckInput`'s arrays; thresholds from `CheckConfig`.

Every rule returns `Finding`s with where they lie (seconds after the input's first stamp) and the demo they
are in, so `--fix-suggest` can turn them into `demos drop` / `demos trim` commands.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from demotape.recorder.config import CheckConfig
from demotape.robot import Pose, at_goal

from ._check_read import CheckInput, Demo, Finding
from .slicer import MAX_TWIST_AGE_NS, twist_in_force

I64 = npt.NDArray[np.int64]


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[first, last] index of each run of True."""
    if not len(mask):
        return []
    m = np.r_[False, mask, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _demo_at(c: CheckInput, stamp: int) -> int | None:
    """The kept demo whose window holds `stamp`, if any."""
    for d in c.demos:
        if d.kept_start_ns <= stamp < d.kept_end_ns:
            return d.demo
    return None


def _period_ns(c: CheckInput) -> float:
    if c.rate_hz:
        return 1e9 / c.rate_hz
    return float(np.median(np.diff(c.frames))) if len(c.frames) > 1 else 1e9 / 30


def _path_m(c: CheckInput, a: int, b: int) -> float:
    """How far the flange moved between stamps a and b [m]."""
    inside = (c.pose_t >= a) & (c.pose_t <= b)
    p = c.pose[inside, :3]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def _unchanged(c: CheckInput, config: CheckConfig) -> list[tuple[int, int]]:
    """Runs of frames that equal the run's first (same bytes, or grey thumbnails within `frozen_diff`)."""
    n = len(c.frames)
    if n < 2:
        return []
    thumbs = None if c.thumbs is None else c.thumbs.astype(np.int16)
    near = np.zeros(n - 1, dtype=bool)
    if thumbs is not None:
        # A frame further than 2 x frozen_diff from its predecessor cannot be within frozen_diff of the run's
        # first (triangle inequality), so only the others are compared with it.
        near = np.abs(np.diff(thumbs, axis=0)).mean(axis=(1, 2)) < 2 * config.frozen_diff
    runs, ref = [], 0
    for k in range(1, n):
        same = c.hashes[k] == c.hashes[ref]
        if not same and thumbs is not None and near[k - 1]:
            same = float(np.abs(thumbs[k] - thumbs[ref]).mean()) < config.frozen_diff
        if not same:
            if k - 1 > ref:
                runs.append((ref, k - 1))
            ref = k
    if n - 1 > ref:
        runs.append((ref, n - 1))
    return runs


def _same_bytes_until(c: CheckInput, a: int, b: int) -> int:
    """The last frame in [a, b] whose bytes are frame `a`'s, from `a` on without a break."""
    k = a
    while k < b and c.hashes[k + 1] == c.hashes[a]:
        k += 1
    return k


def _moving_from(c: CheckInput, a: int, b: int) -> int:
    """The first stamp in [a, b] from which the flange moves (a step over 0.1 mm); b when it does not."""
    inside = np.flatnonzero((c.pose_t >= a) & (c.pose_t <= b))
    steps = np.linalg.norm(np.diff(c.pose[inside, :3], axis=0), axis=1) if len(inside) > 1 else np.zeros(0)
    moving = np.flatnonzero(steps > 1e-4)
    return int(c.pose_t[inside[moving[0]]]) if len(moving) else b


def _featureless(c: CheckInput, a: int, config: CheckConfig) -> bool:
    """Whether frame `a` shows a plain surface and nothing else (its 1/8-scale grey image's standard deviation
    under `frozen_flat_std` grey levels): a view that moving cannot change. A varied scene's plain table
    fills the wrist camera between demos (press: 0.9 s while the flange moved 18 cm, each thumbnail 0.4-0.5 off
    the last), and only a camera that sends the same bytes again is frozen there."""
    return c.thumbs is not None and float(c.thumbs[a].std()) < config.frozen_flat_std


def frozen(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Camera frames unchanged for longer than `frozen_s` while the flange moved `frozen_motion_m` or more (the
    finding starts where the flange starts to move: before that an unchanged view is right). Near-equal frames
    of a featureless view (`_featureless`) are not unchanged: only identical bytes are."""
    out = []
    has_pose = len(c.pose_t) > 1
    for a, b in _unchanged(c, config):
        if _featureless(c, a, config):
            b = _same_bytes_until(c, a, b)
            if b == a:
                continue
        t_a, t_b = int(c.frames[a]), int(c.frames[b])
        if has_pose:
            t_a = _moving_from(c, t_a, t_b)
        if (t_b - t_a) / 1e9 <= config.frozen_s:
            continue
        moved = _path_m(c, t_a, t_b) if has_pose else math.inf
        if moved < config.frozen_motion_m:
            continue  # the robot stood still: an unchanged view is right
        frames = int(np.sum((c.frames >= t_a) & (c.frames <= t_b)))
        what = f" while the arm moved {moved * 100:.1f} cm" if has_pose else ""
        out.append(
            Finding(
                "frozen",
                f"{frames} camera frames unchanged for {(t_b - t_a) / 1e9:.2f} s{what}",
                _demo_at(c, t_a),
                c.seconds(t_a),
                c.seconds(t_b),
            )
        )
    return out


def gaps_and_sags(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Gaps between frames longer than `max_gap_s`; stretches where the rate over `rate_window_s` falls below
    `min_rate_fraction` of the configured rate without such a gap (shards: inside demos only)."""
    t = c.frames
    if len(t) < 2:
        return []
    out = []
    dt = np.diff(t)
    inside = (c.frame_demo[1:] >= 0) & (c.frame_demo[1:] == c.frame_demo[:-1]) if c.kind == "shard" else None
    big = dt > config.max_gap_s * 1e9
    if inside is not None:
        big &= inside
    for k in np.flatnonzero(big):
        out.append(
            Finding(
                "gap",
                f"no camera frame for {dt[k] / 1e9:.2f} s",
                _demo_at(c, int(t[k])),
                c.seconds(t[k]),
                c.seconds(t[k + 1]),
            )
        )
    if c.kind == "shard" and not c.rate_hz:
        return out  # rows of a shard keep a subset of frames: the rate is only known with --fps
    window = round(config.rate_window_s * 1e9)
    expected = config.rate_window_s * 1e9 / _period_ns(c)
    first = np.searchsorted(t, t - window, side="right")
    count = np.arange(len(t)) - first + 1
    gaps_before = np.r_[0, np.cumsum(big)]
    clean = gaps_before[np.arange(len(t))] - gaps_before[np.minimum(first, len(t) - 1)] == 0
    sag = (count < config.min_rate_fraction * expected) & (t >= t[0] + window) & clean
    if inside is not None:
        sag &= np.r_[False, inside]
    for a, b in _runs(sag):
        rate = float(count[a : b + 1].min()) / config.rate_window_s
        start = int(t[a]) - window
        out.append(
            Finding(
                "rate_sag",
                f"camera at {rate:.1f} Hz, below {config.min_rate_fraction:.0%} of {1e9 / _period_ns(c):.1f} Hz",
                _demo_at(c, int(t[a])),
                c.seconds(start),
                c.seconds(t[b]),
            )
        )
    return out


def jitter(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Frame intervals (gaps aside) further than `max_jitter_ms` from the period, in more than
    `jitter_fraction` of them (sessions)."""
    if c.kind == "shard" or len(c.frames) < 3:
        return []
    dt = np.diff(c.frames).astype(np.float64)
    dt = dt[dt <= config.max_gap_s * 1e9]
    off = np.abs(dt - _period_ns(c)) / 1e6
    bad = int(np.sum(off > config.max_jitter_ms))
    if bad <= config.jitter_fraction * len(dt):
        return []
    return [
        Finding(
            "jitter",
            f"{bad} of {len(dt)} frame intervals are more than {config.max_jitter_ms:g} ms off the "
            f"{_period_ns(c) / 1e6:.1f} ms period (worst {off.max():.1f} ms)",
        )
    ]


def pairing(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Demo frames without a twist in force (the slicer's rule: at most 100 ms older), or with a non-finite
    one: the slicer drops them."""
    if not c.pair_twists:
        return []
    demo_frames = np.flatnonzero(c.frame_demo >= 0)
    j = twist_in_force(c.frames[demo_frames], c.twist_t)
    bad = j < 0
    bad[~bad] = ~np.all(np.isfinite(c.twist[j[~bad]]), axis=1)
    out = []
    for a, b in _runs(bad):
        # A run of bad frames stays inside one demo only when its frames are consecutive demo frames.
        for lo, hi in _split_by_demo(c, demo_frames[a : b + 1]):
            ta, tb = int(c.frames[lo]), int(c.frames[hi])
            out.append(
                Finding(
                    "pairing",
                    f"{hi - lo + 1} demo frames have no finite twist within "
                    f"{MAX_TWIST_AGE_NS / 1e6:.0f} ms before them (the slicer drops them)",
                    int(c.frame_demo[lo]),
                    c.seconds(ta),
                    c.seconds(tb),
                )
            )
    return out


def _split_by_demo(c: CheckInput, frames: I64) -> list[tuple[int, int]]:
    cuts = np.flatnonzero(np.diff(c.frame_demo[frames]) != 0) + 1
    return [(int(p[0]), int(p[-1])) for p in np.split(frames, cuts) if len(p)]


def idle(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Stretches of a demo longer than `idle_s` with the operator's twist at rest; a demo idle over 90% of its
    kept time is an idle demo."""
    out = []
    rest = (np.linalg.norm(c.twist[:, :3], axis=1) < config.idle_speed) & (
        np.linalg.norm(c.twist[:, 3:], axis=1) < config.idle_angular
    )
    for d in c.demos:
        inside = np.flatnonzero((c.twist_t >= d.kept_start_ns) & (c.twist_t < d.kept_end_ns))
        if not len(inside):
            continue
        kept = (d.kept_end_ns - d.kept_start_ns) / 1e9
        stretches = []
        for a, b in _runs(rest[inside]):
            ta = int(c.twist_t[inside[a]])
            tb = int(c.twist_t[inside[b + 1]]) if b + 1 < len(inside) else d.kept_end_ns
            if (tb - ta) / 1e9 > config.idle_s:
                stretches.append((ta, tb))
        if sum(tb - ta for ta, tb in stretches) / 1e9 >= 0.9 * kept:
            out.append(
                Finding(
                    "idle_demo",
                    f"the stick is at rest for the whole demo ({kept:.1f} s)",
                    d.demo,
                    c.seconds(d.kept_start_ns),
                    c.seconds(d.kept_end_ns),
                    True,
                )
            )
            continue
        out += [
            Finding(
                "idle",
                f"the stick is at rest for {(tb - ta) / 1e9:.1f} s with the button on",
                d.demo,
                c.seconds(ta),
                c.seconds(tb),
            )
            for ta, tb in stretches
        ]
    return out


def demo_measures(c: CheckInput, d: Demo) -> dict[str, float]:
    """A kept demo's duration [s], frames, flange path length [m], mean speed [m/s] and RMS jerk [m/s^3]."""
    duration = (d.kept_end_ns - d.kept_start_ns) / 1e9
    inside = (c.pose_t >= d.kept_start_ns) & (c.pose_t < d.kept_end_ns)
    p, t = c.pose[inside, :3], c.pose_t[inside] / 1e9
    path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0
    jerk = 0.0
    if len(p) > 4:
        dt = float(np.median(np.diff(t)))
        jerk = float(np.sqrt(np.mean(np.sum(np.diff(p, n=3, axis=0) ** 2, axis=1)))) / dt**3
    frames = int(np.sum(c.frame_demo == d.demo))
    return {
        "duration_s": duration,
        "frames": frames,
        "path_m": path,
        "speed_mps": path / max(duration, 1e-9),
        "jerk": jerk,
    }


def outliers(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Demos whose duration, path length or jerk lies beyond `outlier_z` robust deviations (median and MAD of
    the logarithm) and `outlier_ratio` times the median, with at least `min_demos` demos."""
    if len(c.demos) < config.min_demos:
        return []
    measures = [demo_measures(c, d) for d in c.demos]
    out = []
    for key, name, unit in (("duration_s", "duration", "s"), ("path_m", "path", "m"), ("jerk", "jerk", "m/s^3")):
        v = np.array([m[key] for m in measures])
        if np.any(v <= 0) or (key != "duration_s" and len(c.pose_t) < 2):
            continue
        logv = np.log(v)
        med = float(np.median(logv))
        mad = 1.4826 * float(np.median(np.abs(logv - med)))
        for d, x, lx in zip(c.demos, v, logv, strict=True):
            z = abs(lx - med) / mad if mad > 0 else 0.0
            if z > config.outlier_z and abs(lx - med) > math.log(config.outlier_ratio):
                out.append(
                    Finding(
                        f"outlier_{name}",
                        f"{name} {x:.3g} {unit} against a median of {math.exp(med):.3g} {unit} (robust z {z:.1f})",
                        d.demo,
                        c.seconds(d.kept_start_ns),
                        c.seconds(d.kept_end_ns),
                        True,
                    )
                )
    return out


def _goal_distance(c: CheckInput, stamp: int) -> tuple[float, bool] | None:
    """Distance [m] from the flange to the teacher's aim for the target at `stamp` (the cup task: above the
    cup), and the goal test there, with the target's recorded yaw (0 where the input holds none)."""
    assert c.goal is not None
    jp, jc = np.searchsorted(c.pose_t, stamp, side="right") - 1, np.searchsorted(c.target_t, stamp, side="right") - 1
    if jp < 0 or jc < 0:
        return None
    pose, target = c.pose[jp], c.target[jc]
    yaw = float(c.target_yaw[jc]) if jc < len(c.target_yaw) else 0.0
    distance = float(np.linalg.norm(pose[:3] - c.goal.aim(target, yaw)))
    return distance, at_goal(Pose(*(float(x) for x in pose)), target, c.goal, yaw)


def goal(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Sim sessions: demos whose kept part ends outside the goal test; `wrong_way` when it also ends further
    from the goal than it started. Not for a staged task: its demos end at its last stage (a cube let go in a
    bin, a button let go), not at the `[goal]`'s view, and the stage rules judge them (_check_stages.py)."""
    if c.goal is None or c.stages is not None or not len(c.target_t) or not len(c.pose_t):
        return []
    out = []
    for d in c.demos:
        first, last = _goal_distance(c, d.kept_start_ns), _goal_distance(c, d.kept_end_ns - 1)
        if first is None or last is None or last[1]:
            continue
        where = c.seconds(d.kept_start_ns), c.seconds(d.kept_end_ns)
        if last[0] > first[0] + config.frozen_motion_m:
            out.append(
                Finding(
                    "wrong_way",
                    f"ends {last[0] * 100:.1f} cm from the goal, further than it started ({first[0] * 100:.1f} cm)",
                    d.demo,
                    *where,
                    True,
                )
            )
        else:
            out.append(
                Finding(
                    "goal_not_reached",
                    f"ends {last[0] * 100:.1f} cm from the goal, outside the goal test",
                    d.demo,
                    *where,
                    True,
                )
            )
    return out


RULES: tuple[Callable[[CheckInput, CheckConfig], list[Finding]], ...] = (
    frozen,
    gaps_and_sags,
    jitter,
    pairing,
    idle,
    outliers,
    goal,
)
