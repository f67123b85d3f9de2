"""Cause detectors: the body -> face rules' causes read off any body's kinematics.

One definition of each cause (:data:`b2f.synth.body.CAUSES`), used for the synthetic world's
procedural bodies and for captured ones alike (``b2f synth --bodies``). Every detector is
**causal** — a frame's value depends on that frame and earlier ones only (backward differences,
exponential moving averages) — so a face authored from it follows the body and a streaming model
can in principle predict it; the one clip-level constant is the ground height of ``landing`` and
``footfall`` (the 5th percentile of the clip's foot heights). Inputs are the SMPL-X skeleton's
world joint positions and rotations (y up, metres, 30 fps; :func:`b2f.motion.fk.clip_joints`).

=========  ======================================================================================
cause      detector (levels in [0, 1]; impulses are single frames with a strength in (0, 1])
=========  ======================================================================================
run        horizontal pelvis speed: 0 below 1.9 m/s, 1 above 2.8 m/s
exertion   the largest of 0.35 x run, rising with bent knees (pelvis going up while the knees
           are flexed: squat, lift, crouch rise, jump take-off) and strikes (a wrist faster
           than 3.2-5.7 m/s or, when not running, an ankle faster than 4.5-7.5 m/s, relative to
           the pelvis: punch, slash, kick)
landing    impulse at the first ground contact after at least 0.2 s with both feet 8 cm or
           more above the clip's ground; strength from the pelvis's fall speed
headturn   impulse at each peak of the head's yaw rate relative to the chest above 2.5 rad/s
           (0.6 s apart at least); strength = peak / 8 rad/s
wave       a hand raised to the shoulder or above and moving (relative to the chest), not both
           hands overhead
stretch    both hands above the head, held still
dance      sustained limb motion (1 s average of head, wrist and ankle speeds relative to the
           pelvis) while not travelling and not waving
gesture    an arm moving fast relative to the chest (0.3 s average wrist speed 1-2 m/s), not
           while running: pointing, beckoning, talking hands
nod        impulse at each peak of the head's downward pitch rate (world) above 1.5 rad/s (a bow,
           a nod; 0.6 s apart at least); strength = peak / 5 rad/s
footfall   impulse when a foot that came down at 0.4 m/s or faster (within the last 0.3 s) stops
           within 6 cm of its ground (a step); strength = that speed / 1.5 m/s
=========  ======================================================================================
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.signal import lfilter

from b2f.motion.fk import forward_kinematics
from b2f.motion.skeleton import Skeleton, default_skeleton
from contracts.face import FPS

#: cause names, in the order of :data:`b2f.synth.body.CAUSES`
CAUSE_NAMES: tuple[str, ...] = (
    "exertion", "landing", "headturn", "wave", "dance", "stretch", "run", "gesture", "nod", "footfall",
)  # fmt: skip
RUN_SPEED = (1.9, 2.8)  # m/s: run level 0 -> 1
WRIST_STRIKE = (3.2, 5.7)  # m/s relative to the pelvis
ANKLE_STRIKE = (4.5, 7.5)
FLIGHT_CLEARANCE_M = 0.08
FLIGHT_MIN_S = 0.2
CONTACT_CLEARANCE_M = 0.04
TURN_RATE = 2.5  # rad/s: a head-turn peak
TURN_FULL = 8.0  # rad/s: a head-turn of strength 1
TURN_REFRACTORY_S = 0.6
GESTURE_SPEED = (1.0, 2.0)  # m/s: 0.3 s average wrist speed relative to the chest (arm swing of a walk < 1)
NOD_RATE = 1.5  # rad/s: a downward head-pitch peak (a bow, a nod)
NOD_FULL = 5.0
FOOT_DOWN = 0.4  # m/s: a foot coming down at least this fast ...
FOOT_FULL = 1.5  # m/s: ... strength 1 at this speed
FOOT_GROUND_M = 0.06  # ... stops within this height of its ground
FOOT_REFRACTORY_S = 0.25


def _ema(x: np.ndarray, tau_s: float, fps: float = FPS) -> np.ndarray:
    """Causal exponential moving average along axis 0 (time constant ``tau_s``)."""
    a = 1.0 - np.exp(-1.0 / (tau_s * fps))
    x = np.asarray(x, np.float64)
    zi = (1.0 - a) * x[:1]  # starts at rest on the first frame's value
    return lfilter([a], [1.0, a - 1.0], x, axis=0, zi=zi)[0]


def _rate(x: np.ndarray, fps: float = FPS) -> np.ndarray:
    """Backward difference per second along axis 0 (the first frame repeats the second's)."""
    d = np.diff(x, axis=0, prepend=x[:1]) * fps
    if len(d) > 1:
        d[0] = d[1]
    return d


def _ramp(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Smoothstep from 0 at ``lo`` to 1 at ``hi``."""
    u = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class _Body:
    """Named joint trajectories of one clip."""

    def __init__(self, positions: np.ndarray, rotations: np.ndarray, skeleton: Skeleton, fps: float) -> None:
        self.p, self.r, self.sk, self.fps = positions, rotations, skeleton, fps

    def pos(self, name: str) -> np.ndarray:
        return self.p[:, self.sk.index(name)]

    def rot(self, name: str) -> np.ndarray:
        return self.r[:, self.sk.index(name)]

    def speed(self, name: str, relative_to: str | None = None) -> np.ndarray:
        x = self.pos(name) if relative_to is None else self.pos(name) - self.pos(relative_to)
        return np.linalg.norm(_rate(x, self.fps), axis=-1)


def _run(b: _Body) -> np.ndarray:
    v = np.linalg.norm(_rate(b.pos("pelvis")[:, [0, 2]], b.fps), axis=-1)
    return _ramp(_ema(v, 0.3, b.fps), *RUN_SPEED)


def _knee_flexion(b: _Body, side: str) -> np.ndarray:
    """Knee flexion angle (radians, 0 = straight leg)."""
    thigh = b.pos(f"{side}_hip") - b.pos(f"{side}_knee")
    shin = b.pos(f"{side}_ankle") - b.pos(f"{side}_knee")
    c = (thigh * shin).sum(-1) / np.maximum(np.linalg.norm(thigh, axis=-1) * np.linalg.norm(shin, axis=-1), 1e-9)
    return np.pi - np.arccos(np.clip(c, -1.0, 1.0))


def _exertion(b: _Body, run: np.ndarray) -> np.ndarray:
    bend = _ramp(0.5 * (_knee_flexion(b, "left") + _knee_flexion(b, "right")), np.radians(25), np.radians(65))
    rise = _ramp(_ema(_rate(b.pos("pelvis")[:, 1], b.fps), 0.1, b.fps), 0.05, 0.5) * bend
    wrists = np.maximum(*(_ema(b.speed(f"{s}_wrist", "pelvis"), 0.05, b.fps) for s in ("left", "right")))
    ankles = np.maximum(*(_ema(b.speed(f"{s}_ankle", "pelvis"), 0.05, b.fps) for s in ("left", "right")))
    strike = np.maximum(_ramp(wrists, *WRIST_STRIKE), _ramp(ankles, *ANKLE_STRIKE) * (1.0 - run))
    return _ema(np.maximum.reduce([0.35 * run, rise, 0.8 * strike]), 0.1, b.fps)


def _landing(b: _Body) -> np.ndarray:
    feet = np.stack([b.pos(n)[:, 1] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")], 1).min(1)
    ground = np.percentile(feet, 5)
    fall = -_rate(b.pos("pelvis")[:, 1], b.fps)
    out = np.zeros(len(feet))
    airborne = 0
    need = int(round(FLIGHT_MIN_S * b.fps))
    for t, h in enumerate(feet):
        if h > ground + FLIGHT_CLEARANCE_M:
            airborne += 1
        elif h <= ground + CONTACT_CLEARANCE_M:
            if airborne >= need:
                lo = max(0, t - int(0.2 * b.fps))
                out[t] = float(np.clip(fall[lo : t + 1].max() / 2.0, 0.3, 1.0))
            airborne = 0
    return out


def _headturn(b: _Body) -> np.ndarray:
    rel = np.einsum("nba,nbc->nac", b.rot("spine3"), b.rot("head"))  # chest^T head
    fwd = rel[:, :, 2]
    yaw = np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))
    w = np.abs(_ema(_rate(yaw, b.fps), 0.05, b.fps))
    return _peaks(w, TURN_RATE, TURN_FULL, TURN_REFRACTORY_S, b.fps)


def _peaks(rate: np.ndarray, threshold: float, full: float, refractory_s: float, fps: float) -> np.ndarray:
    """Impulses at the local maxima of ``rate (T,)`` at or above ``threshold``, at least
    ``refractory_s`` apart, strength ``min(1, peak / full)``."""
    out = np.zeros(len(rate))
    last = -np.inf
    for t in range(1, len(rate) - 1):
        if rate[t] >= threshold and rate[t] >= rate[t - 1] and rate[t] > rate[t + 1] and (t - last) / fps >= refractory_s:
            out[t] = min(1.0, rate[t] / full)
            last = t
    return out


def _nod(b: _Body) -> np.ndarray:
    fwd = b.rot("head")[:, :, 2]
    pitch = np.arcsin(np.clip(fwd[:, 1], -1.0, 1.0))  # + = looking up
    down = np.maximum(-_ema(_rate(pitch, b.fps), 0.05, b.fps), 0.0)
    return _peaks(down, NOD_RATE, NOD_FULL, TURN_REFRACTORY_S, b.fps)


def _footfall(b: _Body) -> np.ndarray:
    out = np.zeros(b.p.shape[0])
    back = int(round(0.3 * b.fps))
    for side in ("left", "right"):
        h = b.pos(f"{side}_ankle")[:, 1]
        ground = np.percentile(h, 5)
        down = np.maximum(-_ema(_rate(h, b.fps), 0.03, b.fps), 0.0)
        last = -np.inf
        for t in range(1, len(h)):
            peak = down[max(0, t - back) : t].max()
            if (peak >= FOOT_DOWN and down[t] < 0.25 * peak and down[t - 1] >= 0.25 * peak
                    and h[t] <= ground + FOOT_GROUND_M and (t - last) / b.fps >= FOOT_REFRACTORY_S):
                out[t] = max(out[t], min(1.0, peak / FOOT_FULL))
                last = t
    return out


def _gesture(b: _Body, run: np.ndarray) -> np.ndarray:
    speed = np.maximum(*(_ema(b.speed(f"{s}_wrist", "spine3"), 0.3, b.fps) for s in ("left", "right")))
    return _ramp(speed, *GESTURE_SPEED) * (1.0 - run)


def _arm_activity(b: _Body, side: str) -> np.ndarray:
    return _ramp(_ema(b.speed(f"{side}_wrist", "spine3"), 0.4, b.fps), 0.4, 1.0)


def _hands_overhead(b: _Body) -> np.ndarray:
    head = b.pos("head")[:, 1]
    return _ramp(np.minimum(*(b.pos(f"{s}_wrist")[:, 1] - head for s in ("left", "right"))), 0.0, 0.15)


def _wave(b: _Body) -> np.ndarray:
    level = [
        _ramp(b.pos(f"{s}_wrist")[:, 1] - b.pos(f"{s}_shoulder")[:, 1], -0.05, 0.15) * _arm_activity(b, s)
        for s in ("left", "right")
    ]
    return _ema(np.maximum(*level) * (1.0 - _hands_overhead(b)), 0.2, b.fps)


def _stretch(b: _Body) -> np.ndarray:
    still = 1.0 - np.maximum(*(_arm_activity(b, s) for s in ("left", "right")))
    return _ema(_hands_overhead(b) * still, 0.2, b.fps)


def _dance(b: _Body, run: np.ndarray, wave: np.ndarray) -> np.ndarray:
    names = ("head", "left_wrist", "right_wrist", "left_ankle", "right_ankle")
    limbs = np.mean([b.speed(n, "pelvis") for n in names], axis=0) + np.abs(_rate(b.pos("pelvis")[:, 1], b.fps))
    travel = np.linalg.norm(_rate(b.pos("pelvis")[:, [0, 2]], b.fps), axis=-1)
    still = 1.0 - _ramp(_ema(travel, 0.5, b.fps), 0.5, 1.1)
    return _ramp(_ema(limbs, 1.0, b.fps), 0.7, 1.4) * still * (1.0 - wave) * (1.0 - run)


def detect_causes(
    positions: np.ndarray, rotations: np.ndarray, skeleton: Skeleton | None = None, fps: float = FPS
) -> dict[str, np.ndarray]:
    """Cause signals ``name -> (T,)`` float32 of a body.

    Parameters
    ----------
    positions : ``(T, J, 3)`` world joint positions of ``skeleton`` (metres, y up).
    rotations : ``(T, J, 3, 3)`` world joint rotations.
    skeleton : the joints' skeleton (default: the embedded SMPL-X one).
    fps : frame rate (Motion-X: 30).
    """
    sk = default_skeleton() if skeleton is None else skeleton
    if positions.shape[0] < 2:
        return {c: np.zeros(positions.shape[0], np.float32) for c in CAUSE_NAMES}
    b = _Body(np.asarray(positions, np.float64), np.asarray(rotations, np.float64), sk, fps)
    run = _run(b)
    wave = _wave(b)
    out = {
        "exertion": _exertion(b, run), "landing": _landing(b), "headturn": _headturn(b), "wave": wave,
        "dance": _dance(b, run, wave), "stretch": _stretch(b), "run": run, "gesture": _gesture(b, run),
        "nod": _nod(b), "footfall": _footfall(b),
    }  # fmt: skip
    return {c: np.clip(out[c], 0.0, 1.0).astype(np.float32) for c in CAUSE_NAMES}


def clip_causes(root_orient: np.ndarray, pose_body: np.ndarray, trans: np.ndarray,
                skeleton: Skeleton | None = None) -> dict[str, np.ndarray]:
    """:func:`detect_causes` of SMPL-X body parameters (``(T, 3)``, ``(T, 63)``, ``(T, 3)``)."""
    sk = default_skeleton() if skeleton is None else skeleton
    fk = forward_kinematics(sk, root_orient, np.asarray(pose_body).reshape(len(pose_body), -1, 3), trans,
                            dtype=torch.float64)
    return detect_causes(fk.positions.numpy(), fk.rotations.numpy(), sk)
