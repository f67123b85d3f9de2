"""Procedural SMPL-X body motion for the synthetic world.

A clip is a sequence of actions (:data:`b2f.synth.actions.ACTIONS`), each drawn with a random speed and amplitude,
cross-faded over :data:`BLEND_S` seconds. Each action writes, per frame, Euler angles of the 22
body joints (``R = Rx(ax) Ry(ay) Rz(az)`` in the parent frame; for the root, pitch/yaw offset/roll
relative to the heading), root channels (forward speed, yaw rate, extra height) and the **planned cause
signals** (exertion, landing, head turn, wave, dance, stretch, run) it means to show. The faces are
not made from these: the world reads the causes off the finished body with the detectors of
:mod:`b2f.synth.causes` (as it does for captured bodies); the planned signals are what the
detectors are tested against. Joint limits are applied after blending; the
feet are then put on the ground by forward kinematics. See ``docs/synthetic_world.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from b2f.motion.skeleton import DEFAULT_FOOT_HEIGHT, Skeleton, default_skeleton
from b2f.synth.actions import ACTIONS, N_J, ActionTrack, J, smooth
from contracts.face import FPS

BLEND_S = 0.4
CAUSES = ("exertion", "landing", "headturn", "wave", "dance", "stretch", "run", "gesture", "nod", "footfall")
IMPULSE_CAUSES = ("landing", "headturn", "nod", "footfall")

# (joint, axis) -> (low, high) radians; everything else is limited to +-LIMIT_DEFAULT
LIMIT_DEFAULT = 1.6
_LIMITS: dict[tuple[str, int], tuple[float, float]] = {
    ("left_knee", 0): (0.0, 2.4), ("right_knee", 0): (0.0, 2.4),
    ("left_knee", 1): (-0.1, 0.1), ("right_knee", 1): (-0.1, 0.1),
    ("left_knee", 2): (-0.1, 0.1), ("right_knee", 2): (-0.1, 0.1),
    ("left_hip", 0): (-2.3, 0.7), ("right_hip", 0): (-2.3, 0.7),
    ("left_hip", 2): (-0.3, 0.8), ("right_hip", 2): (-0.8, 0.3),
    ("left_ankle", 0): (-0.7, 0.8), ("right_ankle", 0): (-0.7, 0.8),
    ("spine1", 0): (-0.4, 0.8), ("spine2", 0): (-0.3, 0.5), ("spine3", 0): (-0.3, 0.4),
    ("neck", 0): (-0.5, 0.6), ("head", 0): (-0.6, 0.6),
    ("neck", 1): (-0.7, 0.7), ("head", 1): (-0.9, 0.9),
    ("left_elbow", 1): (-2.5, 0.1), ("right_elbow", 1): (-0.1, 2.5),
    ("left_elbow", 2): (-0.1, 2.0), ("right_elbow", 2): (-2.0, 0.1),
}  # fmt: skip
_LO = np.full((N_J, 3), -LIMIT_DEFAULT)
_HI = np.full((N_J, 3), LIMIT_DEFAULT)
for (_n, _a), (_lo, _hi) in _LIMITS.items():
    _LO[J[_n], _a], _HI[J[_n], _a] = _lo, _hi
_LO[0], _HI[0] = -np.pi, np.pi  # the root channels are free


@dataclass
class BodyMotion:
    """A finished procedural body: SMPL-X parameters plus the cause signals."""

    root_orient: np.ndarray  # (T, 3)
    pose_body: np.ndarray  # (T, 63)
    trans: np.ndarray  # (T, 3)
    planned_causes: dict[str, np.ndarray]  # name -> (T,): what the actions meant (tests of the detectors)
    actions: list[dict]


#: shortest and longest duration of one action (seconds)
ACTION_S = (2.0, 4.0)


def plan_actions(
    rng: np.random.Generator, n_frames: int, actions: list[str] | None = None
) -> list[dict]:
    """Random action plan filling ``n_frames``: ``[{name, start, end, speed, amplitude}]``.

    ``actions`` fixes the sequence of names (split evenly over the clip).
    """
    plan: list[dict] = []
    if actions is not None:
        unknown = [a for a in actions if a not in ACTIONS]
        if unknown or not actions:
            raise ValueError(
                f"unknown or empty actions {unknown or actions}; choose from {', '.join(ACTIONS)}"
            )
        bounds = np.linspace(0, n_frames, len(actions) + 1).round().astype(int)
        names = list(actions)
    else:
        names, bounds_l = [], [0]
        while bounds_l[-1] < n_frames:
            length = int(rng.uniform(*ACTION_S) * FPS)
            end = min(n_frames, bounds_l[-1] + length)
            if n_frames - end < ACTION_S[0] * FPS * 0.5:
                end = n_frames  # no stub at the end
            names.append(str(rng.choice(list(ACTIONS))))
            bounds_l.append(end)
        bounds = np.array(bounds_l)
    for i, name in enumerate(names):
        plan.append({
            "name": name, "start": int(bounds[i]), "end": int(bounds[i + 1]),
            "speed": float(rng.uniform(0.75, 1.3)), "amplitude": float(rng.uniform(0.75, 1.25)),
        })  # fmt: skip
    return plan


def _compose(plan: list[dict], n_frames: int, rng: np.random.Generator) -> ActionTrack:
    """Generate every action over its span plus the blend margins and cross-fade them."""
    h = int(BLEND_S * FPS / 2)
    out = ActionTrack(
        euler=np.zeros((n_frames, N_J, 3)), speed=np.zeros(n_frames),
        yaw_rate=np.zeros(n_frames), lift=np.zeros(n_frames),
        causes={c: np.zeros(n_frames) for c in CAUSES},
    )  # fmt: skip
    frames = np.arange(n_frames)
    for k, step in enumerate(plan):
        lo = 0 if k == 0 else step["start"] - h
        hi = n_frames if k == len(plan) - 1 else step["end"] + h
        tr = ACTIONS[step["name"]](hi - lo, step["speed"], step["amplitude"], rng)
        f = frames[lo:hi]
        w = np.ones(hi - lo)
        if k > 0:
            w *= smooth((f - (step["start"] - h) + 0.5) / (2 * h))
        if k < len(plan) - 1:
            w *= 1.0 - smooth((f - (step["end"] - h) + 0.5) / (2 * h))
        out.euler[lo:hi] += w[:, None, None] * tr.euler
        out.speed[lo:hi] += w * tr.speed
        out.yaw_rate[lo:hi] += w * tr.yaw_rate
        out.lift[lo:hi] += w * tr.lift
        for c, sig in tr.causes.items():
            out.causes[c][lo:hi] += (
                (w * sig) if c not in IMPULSE_CAUSES else np.where(w > 0.5, sig, 0.0)
            )
    return out


def _fk_positions(skeleton: Skeleton, root_r: np.ndarray, body_r: np.ndarray) -> np.ndarray:
    """Joint positions ``(T, J, 3)`` at zero translation (numpy twin of :mod:`b2f.motion.fk`, used only
    for grounding; the jaw, eyes and fingers keep their rest orientation)."""
    off = skeleton.bone_offsets()
    n, n_joints = root_r.shape[0], skeleton.n_joints
    rots = [root_r]
    pos = [np.broadcast_to(off[0], (n, 3))]
    for i in range(1, n_joints):
        p = skeleton.parents[i]
        local = body_r[:, i - 1] if i < N_J else np.eye(3)
        rots.append(rots[p] @ local)
        pos.append(pos[p] + rots[p] @ off[i])
    return np.stack(pos, axis=1)


def synth_body(
    rng: np.random.Generator,
    n_frames: int,
    actions: list[str] | None = None,
    skeleton: Skeleton | None = None,
) -> BodyMotion:
    """A procedural body clip of ``n_frames`` at 30 fps with its cause signals."""
    skeleton = default_skeleton() if skeleton is None else skeleton
    plan = plan_actions(rng, n_frames, actions)
    tr = _compose(plan, n_frames, rng)
    euler = np.clip(tr.euler, _LO, _HI)  # joint limits
    heading = rng.uniform(-np.pi, np.pi) + np.cumsum(tr.yaw_rate) / FPS
    yaw = heading + euler[:, 0, 1]
    root = Rotation.from_euler("zxy", np.stack([euler[:, 0, 2], euler[:, 0, 0], yaw], -1))
    local = Rotation.from_euler("zyx", euler[:, 1:, ::-1].reshape(-1, 3))
    pose_body = local.as_rotvec().reshape(n_frames, 63)
    root_orient = root.as_rotvec()
    # root path on the ground: speed along the heading
    start = rng.uniform(-1.5, 1.5, 2)
    fwd = np.stack([np.sin(heading), np.cos(heading)], -1)
    xz = start + np.cumsum(tr.speed[:, None] * fwd, axis=0) / FPS
    # put the lowest foot joint on the ground (plus the flight height)
    pos = _fk_positions(
        skeleton, root.as_matrix(), local.as_matrix().reshape(n_frames, N_J - 1, 3, 3)
    )
    feet = [skeleton.index(nm) for nm in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
    lowest = pos[:, feet, 1].min(axis=1)
    trans = np.stack([xz[:, 0], DEFAULT_FOOT_HEIGHT + tr.lift - lowest, xz[:, 1]], -1)
    return BodyMotion(
        root_orient=root_orient.astype(np.float32), pose_body=pose_body.astype(np.float32),
        trans=trans.astype(np.float32), planned_causes={c: tr.causes[c].astype(np.float32) for c in CAUSES},
        actions=plan,
    )  # fmt: skip
