"""Model-free motion measures of one side of a stimulus: face amplitude, body and face signals,
pose-hold jerk. Every measure is defined in ``docs/audit.md``.

The inputs are the arrays the renderer shows: the body ``root_orient (T, 3)``, ``body_pose
(T, 21, 3)``, ``trans (T, 3)`` and the face's ARKit weights ``(T, ARKIT_DIM)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2f.arkit.names import ARKIT_NAMES
from b2f.motion.skeleton import default_skeleton
from contracts.face import FPS

#: ARKit channel groups of the face signals (substrings of the ARKit names, converter order)
FACE_GROUPS: dict[str, tuple[str, ...]] = {
    "brows": ("brow",),
    "eyes": ("eyeBlink", "eyeSquint", "eyeWide"),
    "cheeks_nose": ("cheek", "noseSneer"),
    "mouth": ("mouth",),
    "jaw": ("jaw",),
}
#: the mouth / jaw channels of the ``mouth_std`` measure
MOUTH_PREFIXES: tuple[str, ...] = ("mouth", "jaw")
#: joints of the body signals (SMPL-X names)
_WRISTS = ("left_wrist", "right_wrist")
_FEET = ("left_foot", "right_foot")
#: a foot is in contact when within this height (m) of the clip's lowest foot position
CONTACT_HEIGHT_M = 0.04


def _channels(prefixes: tuple[str, ...]) -> list[int]:
    return [i for i, n in enumerate(ARKIT_NAMES) if n.startswith(prefixes)]


def face_std(arkit: np.ndarray) -> float:
    """Face motion amplitude: the mean over the ARKit channels (``ARKIT_DIM``) of the temporal std (weights 0..1)."""
    return float(np.asarray(arkit, dtype=np.float64).std(axis=0).mean())


def face_distance(a: np.ndarray, b: np.ndarray) -> float:
    """How far two faces shown side by side differ: the mean over frames of the RMS over the ARKit
    channels of ``a - b`` (both ``(T, ARKIT_DIM)``, weights 0..1). A held smile beside the neutral
    face (zeros) scores high though neither moves; arms crossing the inset do not enter it."""
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] == 0:
        raise ValueError(f"faces must be (T, K) with T > 0, got {d.shape}")
    return float(np.sqrt((d**2).mean(axis=1)).mean())


def mouth_std(arkit: np.ndarray) -> float:
    """Mouth/jaw motion amplitude: the mean temporal std of the ``mouth*`` and ``jaw*`` channels."""
    a = np.asarray(arkit, dtype=np.float64)[:, _channels(MOUTH_PREFIXES)]
    return float(a.std(axis=0).mean())


def face_signals(arkit: np.ndarray) -> dict[str, np.ndarray]:
    """Face action signals ``{name: (T,)}``: the mean weight of each :data:`FACE_GROUPS` group and
    ``face_speed`` (the norm of the frame-to-frame change of all ARKit weights, per second)."""
    a = np.asarray(arkit, dtype=np.float64)
    out = {name: a[:, [i for i, n in enumerate(ARKIT_NAMES) if any(p in n for p in pats)]].mean(axis=1)
           for name, pats in FACE_GROUPS.items()}
    out["face_speed"] = _speed(a)
    return out


def _speed(x: np.ndarray) -> np.ndarray:
    """``(T,)`` norm of the per-second change of ``x (T, ...)`` (central differences)."""
    v = np.gradient(x.reshape(x.shape[0], -1), axis=0) * FPS
    return np.linalg.norm(v, axis=1)


@dataclass
class Kinematics:
    """Joint positions ``(T, J, 3)`` and rotations ``(T, J, 3, 3)`` with the joint names."""

    positions: np.ndarray
    rotations: np.ndarray
    names: tuple[str, ...]

    def joint(self, name: str) -> int:
        return self.names.index(name)


def kinematics(root_orient: np.ndarray, body_pose: np.ndarray, trans: np.ndarray) -> Kinematics:
    """Forward kinematics of the default skeleton (the procedural avatar's)."""
    import torch  # lazy: torch (forward kinematics) only when an audit runs, not for its --help

    from b2f.motion.fk import forward_kinematics  # lazy: imports torch

    skel = default_skeleton()
    with torch.no_grad():
        fk = forward_kinematics(skel, np.asarray(root_orient), np.asarray(body_pose), np.asarray(trans))
    return Kinematics(fk.positions.double().numpy(), fk.rotations.double().numpy(), tuple(skel.names))


def _angular_speed(rot: np.ndarray) -> np.ndarray:
    """``(T,)`` rad/s of rotations ``(T, 3, 3)``: the angle between consecutive frames."""
    rel = np.einsum("tji,tjk->tik", rot[:-1], rot[1:])  # R_t^T R_{t+1}
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    w = np.arccos(cos) * FPS
    return np.concatenate([w[:1], w]) if len(w) else np.zeros(rot.shape[0])


def body_signals(kin: Kinematics) -> dict[str, np.ndarray]:
    """Body motion signals ``{name: (T,)}`` (definitions in ``docs/audit.md``)."""
    p = kin.positions  # (T, J, 3)
    root = p[:, 0]
    vel = np.gradient(p, axis=0) * FPS  # (T, J, 3) m/s
    speed = np.linalg.norm(vel, axis=2)  # (T, J)
    head = kin.joint("head")
    head_rel = np.einsum("tji,tjk->tik", kin.rotations[:, 0], kin.rotations[:, head])
    feet = [kin.joint(n) for n in _FEET]
    foot_y = p[:, feet, 1]
    contact = (foot_y < foot_y.min() + CONTACT_HEIGHT_M).mean(axis=1)
    return {
        "root_speed": np.linalg.norm(vel[:, 0, [0, 2]], axis=1),
        "root_vy": vel[:, 0, 1],
        "body_speed": speed.mean(axis=1),
        "wrist_speed": speed[:, [kin.joint(n) for n in _WRISTS]].max(axis=1),
        "head_turn": _angular_speed(head_rel),
        "foot_contact": contact,
        "root_height": root[:, 1],
    }


def pose_jerk(kin: Kinematics) -> float:
    """Pose-hold jerk: the 99th percentile over frames of the mean joint jerk magnitude (m/s^3)."""
    p = kin.positions
    if p.shape[0] < 4:
        return 0.0
    jerk = np.diff(p, n=3, axis=0) * FPS**3  # (T-3, J, 3)
    return float(np.percentile(np.linalg.norm(jerk, axis=2).mean(axis=1), 99))
