"""Batched forward kinematics (torch) from SMPL-X axis-angle poses."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from b2f.motion.rotations import axis_angle_to_matrix
from b2f.motion.skeleton import N_BODY_POSE_JOINTS, Skeleton, default_skeleton

if TYPE_CHECKING:
    from b2f.motion.motionx import MotionXClip


@dataclass
class FKResult:
    """Global joint transforms.

    Attributes
    ----------
    positions : ``(..., J, 3)`` world positions in metres.
    rotations : ``(..., J, 3, 3)`` world rotations.
    """

    positions: torch.Tensor
    rotations: torch.Tensor


def _as_tensor(x, dtype=torch.float32) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.to(dtype)
    return torch.as_tensor(np.asarray(x), dtype=dtype)


def forward_kinematics(
    skeleton: Skeleton,
    root_orient,
    body_pose,
    trans,
    jaw_pose=None,
    dtype: torch.dtype = torch.float32,
) -> FKResult:
    """Global joint positions and rotations of ``skeleton`` (SMPL convention).

    The root rotates about its own rest position: ``p_root = rest_root + trans``. Body joints
    1..21 take ``body_pose``; the joint named ``jaw`` (if any) takes ``jaw_pose``; all other joints
    (eyes, fingers) keep the identity local rotation.

    Parameters
    ----------
    skeleton : the kinematic tree with rest joints.
    root_orient : ``(..., 3)`` axis-angle of the pelvis in world.
    body_pose : ``(..., 21, 3)`` (or ``(..., 63)``) local axis-angles of joints 1..21.
    trans : ``(..., 3)`` root translation in metres.
    jaw_pose : optional ``(..., 3)`` local axis-angle of the jaw.
    dtype : computation dtype (numpy inputs are converted).

    Returns
    -------
    FKResult with ``positions (..., J, 3)`` and ``rotations (..., J, 3, 3)``.
    """
    root_orient = _as_tensor(root_orient, dtype)
    body_pose = _as_tensor(body_pose, dtype)
    trans = _as_tensor(trans, dtype)
    if body_pose.shape[-1] == 3 * N_BODY_POSE_JOINTS and body_pose.shape[-2:] != (
        N_BODY_POSE_JOINTS,
        3,
    ):
        body_pose = body_pose.reshape(body_pose.shape[:-1] + (N_BODY_POSE_JOINTS, 3))
    if body_pose.shape[-2:] != (N_BODY_POSE_JOINTS, 3):
        raise ValueError(f"body_pose must be (..., 21, 3), got {tuple(body_pose.shape)}")
    batch = root_orient.shape[:-1]
    j = skeleton.n_joints
    local_aa = torch.zeros(batch + (j, 3), dtype=dtype, device=root_orient.device)
    local_aa[..., 0, :] = root_orient
    n_body = min(N_BODY_POSE_JOINTS, j - 1)
    local_aa[..., 1 : 1 + n_body, :] = body_pose[..., :n_body, :]
    if jaw_pose is not None and "jaw" in skeleton.names:
        local_aa[..., skeleton.index("jaw"), :] = _as_tensor(jaw_pose, dtype)
    local_r = axis_angle_to_matrix(local_aa)  # (..., J, 3, 3)

    offsets = torch.as_tensor(
        skeleton.bone_offsets(), dtype=dtype, device=root_orient.device
    )  # (J, 3)
    parents = skeleton.parents.tolist()
    rots: list[torch.Tensor] = [local_r[..., 0, :, :]]
    poss: list[torch.Tensor] = [offsets[0] + trans]
    for i in range(1, j):
        p = parents[i]
        rots.append(rots[p] @ local_r[..., i, :, :])
        poss.append(poss[p] + (rots[p] @ offsets[i].unsqueeze(-1)).squeeze(-1))
    return FKResult(positions=torch.stack(poss, dim=-2), rotations=torch.stack(rots, dim=-3))


def clip_joints(clip: MotionXClip, skeleton: Skeleton | None = None) -> FKResult:
    """Forward kinematics of a whole clip: ``positions (T, J, 3)``, ``rotations (T, J, 3, 3)``."""
    skeleton = default_skeleton() if skeleton is None else skeleton
    return forward_kinematics(
        skeleton, clip.root_orient, clip.body_pose, clip.trans, jaw_pose=clip.pose_jaw
    )
