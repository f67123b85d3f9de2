"""A source skeleton's motion as local rotations and translations, and its forward kinematics.

Everything here is numpy float64 and in the source's own units and axes; :mod:`b2f.mocap.axes`
converts to metres and y up, :mod:`b2f.mocap.retarget` maps onto SMPL-X.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from b2f.mocap.bvh_reader import BvhMotion
from b2f.mocap.resample import lerp, slerp

logger = logging.getLogger(__name__)

#: a leading frame whose joint rotations are all below this (degrees) is a rest-pose candidate
REST_FRAME_MAX_DEG = 0.5
#: ... and it is dropped when the next frame differs from it by more than this (degrees)
REST_FRAME_JUMP_DEG = 5.0


@dataclass
class SourceMotion:
    """Local motion of a source skeleton.

    Attributes
    ----------
    names : joint names, parents first.
    parents : ``(J,)`` parent index, -1 for the root.
    rest_local : ``(J, 3)`` rest offsets from the parent (source units).
    quats : ``(N, J, 4)`` local rotations as unit quaternions (scipy order x, y, z, w).
    trans : ``(N, J, 3)`` local translations (the offset, or the position channels).
    fps : frame rate.
    """

    names: list[str]
    parents: np.ndarray
    rest_local: np.ndarray
    quats: np.ndarray
    trans: np.ndarray
    fps: float

    @property
    def n_frames(self) -> int:
        return int(self.quats.shape[0])

    def rest_positions(self) -> np.ndarray:
        """``(J, 3)`` joint positions of the rest pose (every channel zero), source units."""
        pos = np.zeros_like(self.rest_local)
        for j, p in enumerate(self.parents):
            pos[j] = self.rest_local[j] + (pos[p] if p >= 0 else 0.0)
        return pos

    def take(self, index: np.ndarray) -> SourceMotion:
        return SourceMotion(self.names, self.parents, self.rest_local, self.quats[index], self.trans[index], self.fps)

    def resampled(self, times: np.ndarray, fps: float) -> SourceMotion:
        """Frames at ``times`` (seconds): SLERP of rotations, linear translations."""
        return SourceMotion(
            self.names, self.parents, self.rest_local,
            slerp(self.quats, times, self.fps), lerp(self.trans, times, self.fps), fps,
        )  # fmt: skip

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: world rotations ``(N, J, 3, 3)`` and positions ``(N, J, 3)``."""
        n, j = self.quats.shape[:2]
        local = Rotation.from_quat(self.quats.reshape(-1, 4)).as_matrix().reshape(n, j, 3, 3)
        rot = np.empty_like(local)
        pos = np.empty((n, j, 3))
        for k, p in enumerate(self.parents):
            if p < 0:
                rot[:, k] = local[:, k]
                pos[:, k] = self.trans[:, k]
            else:
                rot[:, k] = rot[:, p] @ local[:, k]
                pos[:, k] = pos[:, p] + np.einsum("nab,nb->na", rot[:, p], self.trans[:, k])
        return rot, pos


def from_bvh(motion: BvhMotion) -> SourceMotion:
    """Channels of a parsed BVH as local quaternions and translations."""
    frames = motion.frames
    n, j = frames.shape[0], len(motion.joints)
    quats = np.zeros((n, j, 4))
    quats[..., 3] = 1.0
    trans = np.broadcast_to(motion.offsets, (n, j, 3)).copy()
    by_order: dict[str, list[int]] = {}
    for k, joint in enumerate(motion.joints):
        for col, axis in joint.position_columns():
            trans[:, k, axis] = frames[:, col]
        if joint.rotation_order:
            by_order.setdefault(joint.rotation_order, []).append(k)
    for order, joints in by_order.items():  # one scipy call per channel order
        cols = np.array([motion.joints[k].rotation_columns() for k in joints])  # (G, len(order))
        angles = frames[:, cols]  # (N, G, len(order))
        rot = Rotation.from_euler(order.upper(), angles.reshape(-1, len(order)), degrees=True)
        quats[:, joints] = rot.as_quat().reshape(n, len(joints), 4)
    return SourceMotion(motion.names, motion.parents, motion.offsets, quats, trans, motion.fps)


def rest_frame_first(motion: BvhMotion) -> bool:
    """Whether frame 0 is a calibration/rest frame: every non-root joint rotation channel is ~0
    and frame 1 jumps away from it."""
    if motion.frames.shape[0] < 2:
        return False
    cols = [c for joint in motion.joints[1:] for c in joint.rotation_columns()]
    if not cols:
        return False
    first = motion.frames[0, cols]
    jump = np.abs(motion.frames[1, cols] - first).max()
    return bool(np.abs(first).max() < REST_FRAME_MAX_DEG and jump > REST_FRAME_JUMP_DEG)
