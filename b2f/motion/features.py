"""The 144-dim body content feature and the 53-dim face feature (OFFICIAL_B2F.md §1, §7).

Body feature per frame: for each of the 12 :data:`~b2f.motion.skeleton.FEATURE_JOINTS` (official order,
wrists twice), ``[position 3, rot6d 6, velocity 3]`` in that frame's character frame, joint-major:
``feature[12 j : 12 j + 12]``. The character frame has its origin at the root projected on the
ground (y = 0), y up, and +z along the root's forward (its rest +z axis) projected on the ground.
Velocities are forward differences times fps, the first frame extrapolated
(``v0 = v1 - (v3 - v2)``), computed in world and then rotated into the character frame.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from b2f.motion.face import clip_expression, join_face
from b2f.motion.fk import clip_joints
from b2f.motion.rotations import matrix_to_rot6d
from b2f.motion.skeleton import FEATURE_JOINTS, Skeleton, default_skeleton

if TYPE_CHECKING:
    from b2f.motion.motionx import MotionXClip

BODY_DIM = 144
N_FEATURE_JOINTS = len(FEATURE_JOINTS)  # 12
PER_JOINT = 12  # pos 3 + rot6d 6 + vel 3


def _t(x) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.to(torch.float64)
    return torch.as_tensor(np.asarray(x), dtype=torch.float64)


def joint_velocities(positions: torch.Tensor | np.ndarray, fps: float = 30.0) -> torch.Tensor:
    """Velocities by the CharacterAnimationTools rule, ``(T, ..., 3)`` -> ``(T, ..., 3)``.

    ``v_t = (p_t - p_{t-1}) fps`` for t >= 1; ``v_0 = v_1 - (v_3 - v_2)`` (needs T >= 4; for
    T in {2, 3} ``v_0 = v_1``; a single frame has zero velocity).
    """
    p = _t(positions)
    v = torch.zeros_like(p)
    n = p.shape[0]
    if n >= 2:
        v[1:] = (p[1:] - p[:-1]) * fps
        v[0] = v[1] - (v[3] - v[2]) if n >= 4 else v[1]
    return v


def character_frame(root_rotation, root_translation) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-frame character frame from the root.

    Parameters
    ----------
    root_rotation : ``(T, 3, 3)`` world rotation of the root.
    root_translation : ``(T, 3)`` world position of the root.

    Returns
    -------
    rotation ``(T, 3, 3)`` (columns: x = cross(up, heading), y = up, z = heading) and origin
    ``(T, 3)`` (root with y = 0).
    """
    r = _t(root_rotation)
    origin = _t(root_translation).clone()
    origin[..., 1] = 0.0
    heading = r[..., :, 2].clone()  # R @ (0, 0, 1)
    heading[..., 1] = 0.0
    heading = heading / heading.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    hx, hz = heading[..., 0], heading[..., 2]
    zero, one = torch.zeros_like(hx), torch.ones_like(hx)
    x_axis = torch.stack([hz, zero, -hx], -1)
    y_axis = torch.stack([zero, one, zero], -1)
    rot = torch.stack([x_axis, y_axis, heading], dim=-1)  # columns
    return rot, origin


def body_features_from_joints(
    positions,
    rotations,
    root_rotation,
    root_translation,
    fps: float = 30.0,
) -> np.ndarray:
    """The 144-dim body feature from global joint transforms.

    Parameters
    ----------
    positions : ``(T, 12, 3)`` world positions (metres, y up) of the feature joints.
    rotations : ``(T, 12, 3, 3)`` world rotations of the feature joints.
    root_rotation : ``(T, 3, 3)`` world rotation of the root.
    root_translation : ``(T, 3)`` world position of the root.
    fps : frame rate for velocities.

    Returns
    -------
    ``(T, 144)`` float32, joint-major ``[pos 3, rot6d 6, vel 3]`` in the character frame.
    """
    p = _t(positions)
    r = _t(rotations)
    if p.ndim != 3 or p.shape[1:] != (N_FEATURE_JOINTS, 3):
        raise ValueError(f"positions must be (T, 12, 3), got {tuple(p.shape)}")
    if r.shape != p.shape + (3,):
        raise ValueError(f"rotations must be (T, 12, 3, 3), got {tuple(r.shape)}")
    vel = joint_velocities(p, fps)  # (T, 12, 3)
    c_rot, origin = character_frame(root_rotation, root_translation)  # (T,3,3), (T,3)
    c_inv = c_rot.transpose(-1, -2)[:, None]  # (T, 1, 3, 3)
    local_pos = (c_inv @ (p - origin[:, None]).unsqueeze(-1)).squeeze(-1)  # (T, 12, 3)
    local_rot = c_inv @ r  # (T, 12, 3, 3)
    local_vel = (c_inv @ vel.unsqueeze(-1)).squeeze(-1)  # (T, 12, 3)
    feat = torch.cat([local_pos, matrix_to_rot6d(local_rot), local_vel], dim=-1)  # (T, 12, 12)
    return feat.reshape(p.shape[0], BODY_DIM).numpy().astype(np.float32)


def body_features(clip: MotionXClip, skeleton: Skeleton | None = None) -> np.ndarray:
    """``(T, 144)`` float32 body feature of a Motion-X clip (FK on ``skeleton``, default rest)."""
    skeleton = default_skeleton() if skeleton is None else skeleton
    fk = clip_joints(clip, skeleton)
    idx = skeleton.indices(FEATURE_JOINTS)
    root = 0
    return body_features_from_joints(
        fk.positions[:, idx],
        fk.rotations[:, idx],
        fk.rotations[:, root],
        fk.positions[:, root],
        fps=clip.fps,
    )


#: the body inputs a model can take (``extra["body_kind"]`` of a checkpoint)
BODY_KINDS: tuple[str, ...] = ("features", "smpl_pose")


def model_body(clip: MotionXClip, kind: str = "features") -> np.ndarray:
    """A model's body input for ``clip``: the content feature ``(T, 144)`` (``"features"``) or, for
    the Table 1 ablation (``"smpl_pose"``), the raw SMPL-X root + body axis-angles ``(T, 66)``."""
    if kind == "features":
        return body_features(clip)
    if kind == "smpl_pose":
        return np.concatenate([clip.root_orient, clip.pose_body], axis=1).astype(np.float32)
    raise ValueError(f"unknown body kind {kind!r} (known: {', '.join(BODY_KINDS)})")


def face_features(clip: MotionXClip) -> np.ndarray:
    """``(T, 53)`` float32 face vector in internal order ``[expr 50 clipped to [-5, 5], jaw 3]``."""
    return join_face(clip_expression(clip.face_expr), clip.pose_jaw).astype(np.float32)


def clip_features(
    clip: MotionXClip, skeleton: Skeleton | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(body (T, 144), face (T, 53))`` of a clip."""
    return body_features(clip, skeleton), face_features(clip)
