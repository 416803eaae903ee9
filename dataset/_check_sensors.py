"""The rules of `demotape check` for the sensors beyond the wrist camera (docs/dataset.md, "Checking sensors"):
each named camera's rate, frozen frames and skew against the wrist camera, a camera that never sends a frame;
the wrench's NaN samples, staleness, saturation and drift at rest.

A named camera's rate and frozen frames are the wrist camera's rules (`_check_rules.gaps_and_sags`, `frozen`)
run on its frames against its own `rate_hz`; their findings name its topic. The thresholds not shared with the
wrist camera's (`recorder.config.CheckConfig`) are this module's constants, documented with the rules.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from demotape.recorder import topics
from demotape.recorder.config import CheckConfig

from ._check_read import CheckInput, Finding
from ._check_rules import _demo_at, _runs, frozen, gaps_and_sags
from ._check_sensor_read import CameraTrack, SensorTracks

# A named camera's frames logged this much later after capture than the wrist frames are, for at least
# SKEW_FRAMES frames in a row, lag them: more than a 30 Hz tick, with room for a scheduler's hiccup.
MAX_SKEW_S = 0.05
SKEW_FRAMES = 3
# No wrench sample for this long while the session runs is a stale sensor (a 125 Hz sensor sends 125).
STALE_S = 1.0
# A sample within this fraction of the sensor's range (`wrench.range_force`, `range_torque`) is at the range.
RANGE_FRACTION = 0.999
# Where the range is unknown: this many identical samples in a row on one axis, at least this large, is clipping
# (a live sensor's noise changes every sample).
CLIP_SAMPLES = 10
CLIP_FORCE_N = 20.0
CLIP_TORQUE_NM = 2.0
# The arm is at rest where the flange moves less than REST_STEP_M between poses; the mean wrench over a window of
# REST_S at rest outside the demos (no contact) further than DRIFT_FORCE_N / DRIFT_TORQUE_NM from the first such
# window's drifts (a UR e-Series sensor is good to a few N over its 50 N range).
REST_S = 1.0
REST_STEP_M = 1e-4
DRIFT_FORCE_N = 2.0
DRIFT_TORQUE_NM = 0.2

F64 = npt.NDArray[np.float64]


def _span(c: CheckInput, a: int, b: int) -> str:
    return f"at {c.seconds(a):.2f}-{c.seconds(b):.2f} s"


def _camera_input(c: CheckInput, cam: CameraTrack) -> CheckInput:
    """The session as the wrist camera's rules see it, with this camera's frames."""
    none = np.full(len(cam.stamps), -1, dtype=np.int64)
    return replace(c, frames=cam.stamps, hashes=cam.hashes, thumbs=cam.thumbs, rate_hz=cam.rate_hz, frame_demo=none)


def _named(finding: Finding, cam: CameraTrack) -> Finding:
    """A wrist camera rule's finding as the named camera's: its name, topic and time first."""
    where = "" if finding.start_s is None else f" at {finding.start_s:.2f}-{(finding.end_s or finding.start_s):.2f} s"
    detail = f"camera {cam.name} ({cam.topic}){where}: {finding.detail.replace('camera ', '', 1)}"
    return finding._replace(detail=detail)


def camera_frames(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Per named camera: frozen frames, gaps and a rate below its `rate_hz` (the wrist camera's rules), and a
    camera that never sends a frame (`camera_silent`)."""
    if c.sensors is None:
        return []
    out = []
    for cam in c.sensors.cameras.values():
        if not len(cam.stamps):
            rate = f" (listed at {cam.rate_hz:g} Hz)" if cam.rate_hz else ""
            detail = f"camera {cam.name} ({cam.topic}) never sends a frame{rate}: the slicer refuses the session"
            out.append(Finding("camera_silent", detail))
            continue
        view = _camera_input(c, cam)
        out += [_named(f, cam) for rule in (frozen, gaps_and_sags) for f in rule(view, config)]
    return out


def camera_skew(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Runs of at least SKEW_FRAMES frames of a named camera logged more than MAX_SKEW_S later after their capture
    than the wrist frames are (their frames lag the wrist's)."""
    if c.sensors is None:
        return []
    out = []
    for cam in c.sensors.cameras.values():
        if cam.lag_ns is None or not len(cam.lag_ns):
            continue
        for a, b in _runs(np.abs(cam.lag_ns) > MAX_SKEW_S * 1e9):
            if b - a + 1 < SKEW_FRAMES:
                continue
            ta, tb = int(cam.stamps[a]), int(cam.stamps[b])
            worst = float(np.abs(cam.lag_ns[a : b + 1]).max()) / 1e6
            detail = (
                f"camera {cam.name} ({cam.topic}) {_span(c, ta, tb)}: {b - a + 1} frames lag the wrist frames by up "
                f"to {worst:.0f} ms (more than {MAX_SKEW_S * 1e3:.0f} ms)"
            )
            out.append(Finding("camera_skew", detail, _demo_at(c, ta), c.seconds(ta), c.seconds(tb)))
    return out


def _wrench(c: CheckInput) -> SensorTracks | None:
    return c.sensors if c.sensors is not None and c.sensors.wrench_t is not None else None


def wrench_nonfinite(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """NaN or infinite wrench samples, a finding per run."""
    s = _wrench(c)
    if s is None or s.wrench_t is None:
        return []
    out = []
    for a, b in _runs(~np.all(np.isfinite(s.wrench), axis=1)):
        ta, tb = int(s.wrench_t[a]), int(s.wrench_t[b])
        what = f"{b - a + 1} NaN or infinite samples (the slicer refuses the session)"
        detail = f"{topics.WRENCH.name} {_span(c, ta, tb)}: {what}"
        out.append(Finding("wrench_nonfinite", detail, _demo_at(c, ta), c.seconds(ta), c.seconds(tb)))
    return out


def wrench_stale(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """No wrench sample for STALE_S or longer while the session runs (its first to its last wrist frame)."""
    s = _wrench(c)
    if s is None or s.wrench_t is None:
        return []
    start, end = int(c.frames[0]), int(c.frames[-1])
    t = np.concatenate([[start], s.wrench_t[(s.wrench_t > start) & (s.wrench_t < end)], [end]])
    if not len(s.wrench_t):
        t = np.array([start, end])
    out = []
    for k in np.flatnonzero(np.diff(t) >= STALE_S * 1e9):
        ta, tb = int(t[k]), int(t[k + 1])
        what = f"no sample for {(tb - ta) / 1e9:.2f} s (stale: {STALE_S:g} s or more)"
        detail = f"{topics.WRENCH.name} {_span(c, ta, tb)}: {what}"
        out.append(Finding("wrench_stale", detail, _demo_at(c, ta), c.seconds(ta), c.seconds(tb)))
    return out


def _clipped(s: SensorTracks) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.float64], str]:
    """Per sample, whether it is saturated; the per-axis scale that saturates; and the rule used, for the
    message."""
    w = s.wrench
    rf, rt = s.wrench_spec.get("range_force"), s.wrench_spec.get("range_torque")
    if isinstance(rf, int | float) and isinstance(rt, int | float) and rf > 0 and rt > 0:
        limit = np.array([rf] * 3 + [rt] * 3) * RANGE_FRACTION
        return np.any(np.abs(w) >= limit, axis=1), limit, f"at the sensor's range ({rf:g} N, {rt:g} N m)"
    scale = np.array([CLIP_FORCE_N] * 3 + [CLIP_TORQUE_NM] * 3, dtype=np.float64)
    large = np.abs(w) >= scale
    same = np.r_[np.zeros((1, 6), dtype=bool), w[1:] == w[:-1]]
    flagged = np.zeros(len(w), dtype=bool)
    for axis in range(6):
        for a, b in _runs(large[:, axis] & (same[:, axis] | np.r_[same[1:, axis], False])):
            if b - a + 1 >= CLIP_SAMPLES:
                flagged[a : b + 1] = True
    return (
        flagged,
        scale,
        f"held at one large value ({CLIP_SAMPLES}+ identical samples; the range is not in the metadata)",
    )


def wrench_saturated(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """Runs of saturated wrench samples: at the sensor's range where the metadata gives it, else held at one
    large value."""
    s = _wrench(c)
    if s is None or s.wrench_t is None or not len(s.wrench):
        return []
    flagged, scale, rule = _clipped(s)
    out = []
    for a, b in _runs(flagged & np.all(np.isfinite(s.wrench), axis=1)):
        ta, tb = int(s.wrench_t[a]), int(s.wrench_t[b])
        peak = s.wrench[a : b + 1]
        axis = int(np.argmax(np.abs(peak).max(axis=0) / scale))  # the axis nearest its range: the one saturated
        name, unit = topics.WRENCH.columns[axis], "N" if axis < 3 else "N m"
        value = float(peak[np.argmax(np.abs(peak[:, axis])), axis])
        detail = (
            f"{topics.WRENCH.name} {_span(c, ta, tb)}: {b - a + 1} samples saturated, {rule}: {name} {value:.2f} {unit}"
        )
        out.append(Finding("wrench_saturated", detail, _demo_at(c, ta), c.seconds(ta), c.seconds(tb)))
    return out


def _rests(c: CheckInput) -> list[tuple[int, int]]:
    """The windows [ns] of REST_S each in which the flange stays still outside the demos (a long rest gives
    several): between demos the tool touches nothing, so a still sensor should read the same."""
    if len(c.pose_t) < 2:
        return []
    still = np.linalg.norm(np.diff(c.pose[:, :3], axis=0), axis=1) < REST_STEP_M
    out = []
    window = round(REST_S * 1e9)
    for a, b in _runs(still):
        ta, tb = int(c.pose_t[a]), int(c.pose_t[b + 1])
        out += [(t, t + window) for t in range(ta, tb - window + 1, window)]
    return [(a, b) for a, b in out if not any(a < end and start < b for start, end in c.recorded)]


def wrench_drift(c: CheckInput, config: CheckConfig) -> list[Finding]:
    """The mean wrench over a window of REST_S with the arm still outside the demos further than DRIFT_FORCE_N
    (force) or DRIFT_TORQUE_NM (torque) from the first such window's: the sensor drifts. One finding, at the
    furthest."""
    s = _wrench(c)
    if s is None or s.wrench_t is None:
        return []
    means = []
    for ta, tb in _rests(c):
        inside = (s.wrench_t >= ta) & (s.wrench_t <= tb) & np.all(np.isfinite(s.wrench), axis=1)
        if inside.sum() >= 2:
            means.append((ta, tb, s.wrench[inside].mean(axis=0)))
    if len(means) < 2:
        return []
    first = means[0][2]
    moved = [
        (float(np.linalg.norm(m[:3] - first[:3])), float(np.linalg.norm(m[3:] - first[3:])), ta, tb)
        for ta, tb, m in means[1:]
    ]
    over = [m for m in moved if m[0] > DRIFT_FORCE_N or m[1] > DRIFT_TORQUE_NM]
    if not over:
        return []
    force, torque, ta, tb = max(over, key=lambda m: max(m[0] / DRIFT_FORCE_N, m[1] / DRIFT_TORQUE_NM))
    start = c.seconds(means[0][0])
    detail = (
        f"{topics.WRENCH.name} {_span(c, ta, tb)}: at rest the mean wrench moved {force:.2f} N and {torque:.3f} N m "
        f"from the rest at {start:.2f} s (drift: more than {DRIFT_FORCE_N:g} N or {DRIFT_TORQUE_NM:g} N m)"
    )
    return [Finding("wrench_drift", detail, None, start, c.seconds(tb))]


SENSOR_RULES: tuple[Callable[[CheckInput, CheckConfig], list[Finding]], ...] = (
    camera_frames,
    camera_skew,
    wrench_nonfinite,
    wrench_stale,
    wrench_saturated,
    wrench_drift,
)
