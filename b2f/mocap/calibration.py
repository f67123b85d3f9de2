"""A leading calibration T- or A-pose, found by the pose itself.

Many captures (CMU's among them) open with a frame in which the actor stands for calibration:
arms straight and out to the sides (T: horizontal, A: about 45 degrees down), legs straight and
vertical; the next frame jumps into the motion. Such a frame need not have zero rotations (CMU's
has the hips turned 17 degrees), so it is found from the joint positions: every leading frame in
that pose is dropped when the frame after them jumps away by far more than the clip moves
between frames. A clip that eases out of a T-pose (no jump) keeps its frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2f.mocap.conventions import JointMap
from b2f.motion.skeleton import BODY_JOINT_NAMES

#: an arm or leg counts as straight when its two bones are within this angle (degrees)
STRAIGHT_MAX_DEG = 20.0
#: a calibration arm is raised this far from hanging down (degrees): A-pose ~45, T-pose ~90
ARM_RAISE_DEG = (30.0, 115.0)
#: ... and points to its own side: its horizontal part within this angle of the shoulder line
ARM_SIDEWAYS_MAX_DEG = 35.0
#: ... the two arms raised alike, within this (degrees)
ARM_SYMMETRY_MAX_DEG = 20.0
#: a calibration thigh hangs within this angle of straight down (degrees)
LEG_VERTICAL_MAX_DEG = 20.0
#: an arm raised more than this (degrees) makes the pose a T-pose, less an A-pose
T_POSE_MIN_RAISE_DEG = 70.0
#: the pose change into the motion must exceed this fraction of the body height (mean joint
#: displacement relative to the pelvis) ...
JUMP_MIN_FRACTION = 0.02
#: ... and this many times the clip's own 95th percentile of that change between frames
JUMP_MIN_RATIO = 5.0

_ARMS = {side: tuple(f"{side}_{p}" for p in ("shoulder", "elbow", "wrist")) for side in ("left", "right")}
_LEGS = {side: tuple(f"{side}_{p}" for p in ("hip", "knee", "ankle")) for side in ("left", "right")}


@dataclass
class Calibration:
    """What :func:`leading_calibration` found: ``frames`` leading frames in a ``pose``
    (``"T-pose"`` or ``"A-pose"``) with the arms raised ``arm_raise_deg`` from hanging down."""

    frames: int = 0
    pose: str = ""
    arm_raise_deg: float = 0.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip((_unit(a) * _unit(b)).sum(-1), -1.0, 1.0)))


def calibration_pose(positions: np.ndarray, joint_map: JointMap) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, whether the actor stands in a calibration T-/A-pose, and the mean arm raise.

    Parameters
    ----------
    positions : ``(N, J, 3)`` source world joint positions (any units and up axis).
    joint_map : SMPL-X body joint -> source joint (its required joints are mapped).

    Returns
    -------
    ``(N,)`` bool and ``(N,)`` degrees (the arms' mean angle from hanging down).
    """
    src = {n: int(joint_map.source[k]) for k, n in enumerate(BODY_JOINT_NAMES)}
    p = {n: positions[:, k] for n, k in src.items() if k >= 0}
    up = _unit(p["head"] - 0.5 * (p["left_ankle"] + p["right_ankle"]))  # (N, 3)
    lateral = p["left_shoulder"] - p["right_shoulder"]
    lateral = _unit(lateral - (lateral * up).sum(-1, keepdims=True) * up)  # towards the actor's left
    ok = np.ones(positions.shape[0], bool)
    raise_deg = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        shoulder, elbow, wrist = (p[n] for n in _ARMS[side])
        upper, fore = elbow - shoulder, wrist - elbow
        ok &= _angle_deg(upper, fore) < STRAIGHT_MAX_DEG
        raised = _angle_deg(upper, -up)
        raise_deg.append(raised)
        ok &= (raised > ARM_RAISE_DEG[0]) & (raised < ARM_RAISE_DEG[1])
        flat = upper - (upper * up).sum(-1, keepdims=True) * up
        ok &= _angle_deg(flat, sign * lateral) < ARM_SIDEWAYS_MAX_DEG
        hip, knee, ankle = (p[n] for n in _LEGS[side])
        ok &= _angle_deg(knee - hip, ankle - knee) < STRAIGHT_MAX_DEG
        ok &= _angle_deg(knee - hip, -up) < LEG_VERTICAL_MAX_DEG
    ok &= np.abs(raise_deg[0] - raise_deg[1]) < ARM_SYMMETRY_MAX_DEG
    return ok, 0.5 * (raise_deg[0] + raise_deg[1])


def _pose_change(positions: np.ndarray, joints: list[int], root: int) -> np.ndarray:
    """``(N-1,)`` mean displacement between consecutive frames of ``joints`` relative to ``root``."""
    rel = positions[:, joints] - positions[:, root : root + 1]  # (N, K, 3)
    return np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean(axis=1)


def leading_calibration(positions: np.ndarray, joint_map: JointMap, height: float) -> Calibration:
    """The leading calibration frames of a clip (see the module docstring); ``frames`` is 0 when
    the clip does not open with one, or is nothing but one.

    ``positions (N, J, 3)`` source world joint positions, ``height`` the body height in their units.
    """
    n = positions.shape[0]
    if n < 3:
        return Calibration()
    pose, raised = calibration_pose(positions, joint_map)
    k = int(np.argmin(pose)) if not pose.all() else n  # the leading run of calibration frames
    if k == 0 or k >= n - 1:
        return Calibration()
    joints = [int(s) for s in joint_map.source if s >= 0]
    change = _pose_change(positions, joints, int(joint_map.source[0]))  # (N-1,)
    jump, ordinary = change[k - 1], float(np.percentile(change[k:], 95))
    if jump < JUMP_MIN_FRACTION * height or jump < JUMP_MIN_RATIO * ordinary:
        return Calibration()
    arm = float(np.mean(raised[:k]))
    return Calibration(frames=k, pose="T-pose" if arm > T_POSE_MIN_RAISE_DEG else "A-pose", arm_raise_deg=arm)
