"""The synthetic world's action library: each action writes, over its ``n`` frames, Euler angles of
the 22 body joints, root channels and the cause signals it means to show (:class:`ActionTrack`).

:data:`ACTIONS` maps a name to its generator ``(n, speed, amplitude, rng) -> ActionTrack``;
:mod:`b2f.synth.body` plans, blends and finishes them into a body.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from b2f.motion.skeleton import BODY_JOINT_NAMES
from contracts.face import FPS

J = {name: i for i, name in enumerate(BODY_JOINT_NAMES)}
N_J = len(BODY_JOINT_NAMES)  # 22


@dataclass
class ActionTrack:
    """What one action writes over its ``n`` frames."""

    euler: np.ndarray  # (n, 22, 3)
    speed: np.ndarray  # (n,) m/s along the heading
    yaw_rate: np.ndarray  # (n,) rad/s
    lift: np.ndarray  # (n,) extra root height (flight) in metres
    causes: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n,)


def smooth(x: np.ndarray) -> np.ndarray:
    """Smoothstep of ``x`` clipped to [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """0 before ``t0``, smooth rise to 1 at ``t1``."""
    return smooth((t - t0) / max(t1 - t0, 1e-6))


def _window(t: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Trapezoid: up from a to b, 1 until c, down to 0 at d."""
    return _ramp(t, a, b) * (1.0 - _ramp(t, c, d))


def _base_pose(n: int) -> np.ndarray:
    """Relaxed standing pose, ``(n, 22, 3)``: arms down, elbows slightly bent."""
    e = np.zeros((n, N_J, 3))
    e[:, J["left_shoulder"], 2] = -1.3
    e[:, J["right_shoulder"], 2] = 1.3
    e[:, J["left_collar"], 2] = -0.1
    e[:, J["right_collar"], 2] = 0.1
    e[:, J["left_elbow"], 1] = -0.25
    e[:, J["right_elbow"], 1] = 0.25
    return e


def _track(n: int) -> ActionTrack:
    return ActionTrack(
        euler=_base_pose(n), speed=np.zeros(n), yaw_rate=np.zeros(n), lift=np.zeros(n)
    )


def _breathe(tr: ActionTrack, t: np.ndarray, rng: np.random.Generator) -> None:
    ph = rng.uniform(0, 2 * np.pi, 3)
    tr.euler[:, J["spine3"], 0] += 0.02 * np.sin(2 * np.pi * 0.25 * t + ph[0])
    tr.euler[:, J["spine1"], 2] += 0.02 * np.sin(2 * np.pi * 0.13 * t + ph[1])
    tr.euler[:, J["head"], 1] += 0.08 * np.sin(2 * np.pi * 0.09 * t + ph[2])


def act_idle(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    tr = _track(n)
    t = np.arange(n) / FPS
    _breathe(tr, t, rng)
    tr.euler[:, J["left_hip"], 2] += rng.uniform(0, 0.08)
    tr.euler[:, J["right_hip"], 2] -= rng.uniform(0, 0.08)
    return tr


def _gait(n: int, s: float, a: float, rng: np.random.Generator, run: bool) -> ActionTrack:
    tr = _track(n)
    t = np.arange(n) / FPS
    f = (1.4 if run else 0.9) * s  # gait cycles per second (two steps each)
    ph = 2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)
    hip_amp = (0.65 if run else 0.4) * a
    knee_amp = (1.3 if run else 0.6) * a
    e = tr.euler
    for side, sign, off in (("left", 1.0, 0.0), ("right", -1.0, np.pi)):
        p = ph + off
        e[:, J[f"{side}_hip"], 0] = -hip_amp * np.sin(p) - (0.15 if run else 0.0)
        e[:, J[f"{side}_knee"], 0] = 0.1 + knee_amp * np.maximum(0.0, np.sin(p + 0.6)) ** 1.5
        e[:, J[f"{side}_ankle"], 0] = 0.15 * a * np.sin(p - 0.5)
        # arms swing against the leg on the same side
        e[:, J[f"{side}_shoulder"], 0] = (0.6 if run else 0.3) * a * np.sin(p)
        if run:
            e[:, J[f"{side}_elbow"], 1] = -sign * 1.3
            e[:, J[f"{side}_shoulder"], 2] = -sign * 1.35
    e[:, J["spine2"], 1] = -0.08 * a * np.sin(ph)
    e[:, 0, 1] = 0.08 * a * np.sin(ph)  # pelvis yaw with the stride
    lean = 0.18 if run else 0.04
    e[:, 0, 0] = lean
    e[:, J["spine1"], 0] += 0.05 if run else 0.0
    e[:, J["head"], 0] = -lean * 0.6
    tr.speed[:] = (3.0 if run else 1.25) * s * np.sqrt(a)
    tr.yaw_rate[:] = rng.uniform(-0.45, 0.45)
    if run:
        tr.causes["run"] = np.ones(n)
        tr.causes["exertion"] = np.full(n, 0.35)
        tr.lift[:] = 0.04 * np.abs(np.sin(2 * ph))  # flight phases
    return tr


def act_walk(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    return _gait(n, s, a, rng, run=False)


def act_run(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    return _gait(n, s, a, rng, run=True)


def act_jump(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    """Counter-movement jumps: crouch, take-off (exertion), flight, landing (impulse)."""
    tr = _track(n)
    t = np.arange(n) / FPS
    dur = n / FPS
    crouch, flight, absorb, rest = 0.4 / s, 0.35 + 0.15 * a, 0.3, 0.5
    cycle = crouch + flight + absorb + rest
    n_jumps = max(1, int((dur - 0.4) // cycle))
    start = 0.3 + rng.uniform(0, max(dur - 0.4 - n_jumps * cycle, 0.0))
    knee = np.zeros(n)
    arms = np.zeros(n)
    exert = np.zeros(n)
    land = np.zeros(n)
    depth = 0.9 + 0.4 * (a - 1.0)
    g = 9.81
    for k in range(n_jumps):
        t0 = start + k * cycle
        t_off = t0 + crouch
        t_land = t_off + flight
        down = _window(t, t0, t_off - 0.08, t_off - 0.08, t_off)
        land_bend = _window(t, t_land, t_land + 0.12, t_land + 0.12, t_land + absorb + 0.2)
        knee += depth * 1.2 * down + 0.8 * depth * land_bend
        in_air = (t >= t_off) & (t < t_land)
        knee += np.where(in_air, 0.35, 0.0)
        tau = t - t_off
        tr.lift += np.where(in_air, 0.5 * g * tau * (flight - tau), 0.0)
        arms += 0.7 * down - 1.3 * _window(t, t_off - 0.1, t_off + 0.05, t_off + 0.2, t_land + 0.1)
        exert += _window(t, t0 + 0.5 * crouch, t_off - 0.05, t_off, t_off + 0.12)
        i_land = int(round(t_land * FPS))
        if 0 <= i_land < n:
            land[i_land] = min(1.0, 0.6 + 0.4 * a)
    e = tr.euler
    for side in ("left", "right"):
        e[:, J[f"{side}_knee"], 0] = knee
        e[:, J[f"{side}_hip"], 0] = -0.85 * knee
        e[:, J[f"{side}_ankle"], 0] = -0.35 * knee
        e[:, J[f"{side}_shoulder"], 0] = arms
    e[:, J["spine1"], 0] = 0.35 * knee
    e[:, J["head"], 0] = -0.2 * knee
    tr.causes["exertion"] = np.clip(exert, 0, 1)
    tr.causes["landing"] = land
    return tr


def _squat_like(n: int, s: float, a: float, rng: np.random.Generator, lift: bool) -> ActionTrack:
    """Repeated squats, or lifting a heavy object: slow rise under load = exertion."""
    tr = _track(n)
    t = np.arange(n) / FPS
    dur = n / FPS
    down_s, hold_s, up_s, top_s = 0.8 / s, 0.4, (1.4 if lift else 1.0) / s, 0.5
    cycle = down_s + hold_s + up_s + top_s
    reps = max(1, int((dur - 0.3) // cycle))
    depth = np.zeros(n)
    exert = np.zeros(n)
    d = min(1.0, 0.75 + 0.25 * a)
    for k in range(reps):
        t0 = 0.2 + k * cycle
        t1, t2, t3 = t0 + down_s, t0 + down_s + hold_s, t0 + down_s + hold_s + up_s
        depth += d * _window(t, t0, t1, t2, t3)
        w = 1.0 if lift else 0.8
        exert += w * _window(t, t2 - 0.15, t2 + 0.1, t3 - 0.2, t3 + 0.05)
        exert += (0.5 if lift else 0.3) * _window(t, t1, t1 + 0.1, t2 - 0.1, t2)
    e = tr.euler
    for side, sign in (("left", 1.0), ("right", -1.0)):
        e[:, J[f"{side}_knee"], 0] = 1.9 * depth
        e[:, J[f"{side}_hip"], 0] = -1.75 * depth
        e[:, J[f"{side}_hip"], 2] = sign * 0.15 * depth
        e[:, J[f"{side}_ankle"], 0] = -0.45 * depth
        # arms reach down and forward to the load (lift) or forward for balance (squat)
        # arms first hang straight down (z), then swing forward about x (R = Rx Ry Rz)
        e[:, J[f"{side}_shoulder"], 2] = -sign * (1.3 + 0.2 * depth)
        e[:, J[f"{side}_shoulder"], 0] = -(0.35 if lift else 1.4) * depth
    e[:, J["spine1"], 0] = (0.55 if lift else 0.25) * depth
    e[:, J["spine2"], 0] = (0.25 if lift else 0.1) * depth
    e[:, J["head"], 0] = -0.3 * depth
    tr.causes["exertion"] = np.clip(exert, 0, 1)
    return tr


def act_squat(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    return _squat_like(n, s, a, rng, lift=False)


def act_lift(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    return _squat_like(n, s, a, rng, lift=True)


def act_wave(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    """Raise one arm, wave the forearm at 2-3 Hz, lower it."""
    tr = _track(n)
    t = np.arange(n) / FPS
    dur = n / FPS
    side = "left" if rng.random() < 0.5 else "right"
    sign = 1.0 if side == "left" else -1.0
    up = _window(t, 0.1, 0.5, dur - 0.6, dur - 0.15)
    f = rng.uniform(2.0, 3.0) * s
    osc = 0.4 * a * np.sin(2 * np.pi * f * t)
    e = tr.euler
    sh = J[f"{side}_shoulder"]
    e[:, sh, 2] = (1 - up) * e[:, sh, 2] + up * sign * 0.25
    e[:, J[f"{side}_elbow"], 1] = (1 - up) * e[:, J[f"{side}_elbow"], 1] - up * sign * 0.3
    e[:, J[f"{side}_elbow"], 2] = up * sign * (1.4 + osc)
    e[:, J["head"], 2] = -sign * 0.08 * up
    tr.causes["wave"] = up * _ramp(t, 0.5, 0.8)
    return tr


def act_headturn(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    """Rapid head turns (0.15-0.25 s) to a side, hold, slow return: onset = startle impulse."""
    tr = _track(n)
    t = np.arange(n) / FPS
    dur = n / FPS
    _breathe(tr, t, rng)
    yaw = np.zeros(n)
    onset = np.zeros(n)
    n_turns = 1 if dur < 3.0 else 2
    slot = dur / n_turns
    for k in range(n_turns):
        t0 = k * slot + rng.uniform(0.3, max(0.35, slot - 1.6))
        fast = rng.uniform(0.15, 0.25) / s
        amp = rng.choice([-1.0, 1.0]) * rng.uniform(0.8, 1.2) * a
        yaw += amp * _window(t, t0, t0 + fast, t0 + fast + 0.7, t0 + fast + 1.3)
        i0 = int(round(t0 * FPS))
        if i0 < n:
            onset[i0] = min(1.0, abs(amp) / fast / 6.0)
    e = tr.euler
    e[:, J["neck"], 1] += 0.4 * yaw
    e[:, J["head"], 1] += 0.6 * yaw
    e[:, J["spine3"], 1] += 0.1 * yaw
    tr.causes["headturn"] = onset
    return tr


def act_dance(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    """Rhythmic bounce, hip sway, alternating arms, swaying heading."""
    tr = _track(n)
    t = np.arange(n) / FPS
    beat = rng.uniform(1.6, 2.2) * s
    ph = 2 * np.pi * beat * t
    e = tr.euler
    bounce = 0.25 + 0.2 * a * (0.5 + 0.5 * np.cos(ph))
    for side, sign, off in (("left", 1.0, 0.0), ("right", -1.0, np.pi)):
        e[:, J[f"{side}_knee"], 0] = bounce
        e[:, J[f"{side}_hip"], 0] = -0.6 * bounce
        arm = 0.5 + 0.5 * np.sin(ph / 2 + off)
        e[:, J[f"{side}_shoulder"], 2] = sign * (-1.2 + 1.6 * a * arm)
        e[:, J[f"{side}_elbow"], 1] = -sign * (0.4 + 0.8 * arm)
    e[:, 0, 2] = 0.1 * a * np.sin(ph / 2)
    e[:, J["spine2"], 1] = 0.2 * a * np.sin(ph / 2)
    e[:, J["head"], 2] = 0.1 * a * np.sin(ph / 2 + 1.0)
    tr.yaw_rate[:] = 0.8 * np.sin(2 * np.pi * 0.2 * t + rng.uniform(0, 2 * np.pi))
    tr.causes["dance"] = np.ones(n)
    return tr


def act_crouch(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    """Go down into a deep crouch, look around, stand up (exertion while rising)."""
    tr = _track(n)
    t = np.arange(n) / FPS
    dur = n / FPS
    t1, t2 = 0.2 + 0.6 / s, max(0.9 + 0.6 / s, dur - 0.3 - 0.8 / s)
    t3 = t2 + 0.8 / s
    depth = _window(t, 0.2, t1, t2, t3)
    e = tr.euler
    for side in ("left", "right"):
        e[:, J[f"{side}_knee"], 0] = 2.2 * depth
        e[:, J[f"{side}_hip"], 0] = -2.0 * depth
        e[:, J[f"{side}_ankle"], 0] = -0.55 * depth
        e[:, J[f"{side}_shoulder"], 0] = -0.7 * depth
    e[:, J["spine1"], 0] = 0.45 * depth
    e[:, J["head"], 0] = -0.35 * depth
    e[:, J["head"], 1] = 0.45 * a * depth * np.sin(2 * np.pi * 0.4 * t)
    tr.causes["exertion"] = 0.7 * _window(t, t2 - 0.1, t2 + 0.1, t3 - 0.15, t3 + 0.05)
    return tr


def act_stretch(n: int, s: float, a: float, rng: np.random.Generator) -> ActionTrack:
    """Both arms overhead, back arched, slowly; the held stretch brings a yawn."""
    tr = _track(n)
    t = np.arange(n) / FPS
    dur = n / FPS
    up = _window(t, 0.2, 0.2 + 1.0 / s, dur - 0.3 - 1.0 / s, dur - 0.3)
    e = tr.euler
    for side, sign in (("left", 1.0), ("right", -1.0)):
        sh = J[f"{side}_shoulder"]
        e[:, sh, 2] = (1 - up) * e[:, sh, 2] + up * sign * 1.45 * min(a, 1.1)
        e[:, J[f"{side}_elbow"], 1] *= 1 - up
    e[:, J["spine2"], 0] = -0.2 * up
    e[:, J["spine3"], 0] = -0.15 * up
    e[:, J["head"], 0] = -0.3 * up
    tr.causes["stretch"] = up * _ramp(t, 0.2 + 1.0 / s, 0.5 + 1.0 / s)
    return tr


ACTIONS: dict[str, Callable[[int, float, float, np.random.Generator], ActionTrack]] = {
    "idle": act_idle, "walk": act_walk, "run": act_run, "jump": act_jump, "squat": act_squat,
    "lift": act_lift, "wave": act_wave, "headturn": act_headturn, "dance": act_dance,
    "crouch": act_crouch, "stretch": act_stretch,
}  # fmt: skip
