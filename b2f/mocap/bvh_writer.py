"""A small BVH (Biovision Hierarchy) writer for SMPL-X body motion.

Layout written:

* the 22 SMPL-X body joints (pelvis root + the 21 of ``pose_body``) of a :class:`Skeleton`
  (default: the embedded rest skeleton), bone ``OFFSET`` = rest offset from the parent; leaves get
  an ``End Site`` continuing their parent bone by half its length;
* root channels ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, other joints
  ``Zrotation Xrotation Yrotation``; the local rotation of a joint is ``R = Rz @ Rx @ Ry``
  (degrees), the usual BVH reading of that channel order;
* the root ``OFFSET`` is 0 and its position channels carry the pelvis world position
  (``rest pelvis + trans``, SMPL convention), so readers that add the root offset and those that
  do not agree;
* units: centimetres by default (``scale=100``; SMPL-X is in metres), y up, as Motion-X.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from b2f.motion.skeleton import BODY_JOINT_NAMES, Skeleton, default_skeleton
from contracts.files import atomic_write_text

CHANNELS_ROOT = "Xposition Yposition Zposition Zrotation Xrotation Yrotation"
CHANNELS_JOINT = "Zrotation Xrotation Yrotation"
EULER_ORDER = "ZXY"  # scipy intrinsic: R = Rz(a) @ Rx(b) @ Ry(c)


def _body_tree(skeleton: Skeleton) -> tuple[list[int], list[int]]:
    idx = [skeleton.index(n) for n in BODY_JOINT_NAMES]
    pos = {j: k for k, j in enumerate(idx)}
    parents = [-1] + [pos[int(skeleton.parents[j])] for j in idx[1:]]
    return idx, parents


def bvh_text(
    root_orient: np.ndarray,
    body_pose: np.ndarray,
    trans: np.ndarray,
    fps: float = 30.0,
    skeleton: Skeleton | None = None,
    scale: float = 100.0,
) -> str:
    """BVH text of a body motion.

    Parameters
    ----------
    root_orient : ``(T, 3)`` axis-angle of the pelvis (world).
    body_pose : ``(T, 63)`` or ``(T, 21, 3)`` local axis-angles of joints 1..21.
    trans : ``(T, 3)`` root translation, metres.
    fps : frame rate.
    skeleton : rest skeleton (default :func:`b2f.motion.skeleton.default_skeleton`).
    scale : unit scale applied to offsets and positions (100: metres -> centimetres).
    """
    skeleton = default_skeleton() if skeleton is None else skeleton
    root_orient = np.asarray(root_orient, dtype=np.float64)
    t = root_orient.shape[0]
    body_pose = np.asarray(body_pose, dtype=np.float64).reshape(t, 21, 3)
    trans = np.asarray(trans, dtype=np.float64)
    if root_orient.shape != (t, 3) or trans.shape != (t, 3):
        raise ValueError(f"BVH: root_orient and trans must be (T, 3), got {root_orient.shape}, {trans.shape}")
    idx, parents = _body_tree(skeleton)
    rest = skeleton.rest_joints[idx] * scale  # (22, 3)
    children: dict[int, list[int]] = {k: [] for k in range(len(idx))}
    for k, p in enumerate(parents[1:], 1):
        children[p].append(k)
    lines = ["HIERARCHY", *_hierarchy(0, 0, rest, parents, children)]
    local = np.concatenate([root_orient[:, None], body_pose], axis=1)  # (T, 22, 3)
    euler = Rotation.from_rotvec(local.reshape(-1, 3)).as_euler(EULER_ORDER, degrees=True).reshape(t, 22, 3)
    root_pos = (skeleton.rest_joints[idx[0]] + trans) * scale  # (T, 3)
    order = _hierarchy_order(0, children)  # the order of the joints' channels in MOTION
    lines += ["MOTION", f"Frames: {t}", f"Frame Time: {1.0 / fps:.7f}"]
    for i in range(t):
        vals = [*root_pos[i]]
        for k in order:
            vals += list(euler[i, k])
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    return "\n".join(lines) + "\n"


def _hierarchy(k: int, depth: int, rest: np.ndarray, parents: list[int], children: dict[int, list[int]]) -> list[str]:
    """The HIERARCHY lines of joint ``k`` and its subtree (rest positions ``rest`` in file units)."""
    pad = "\t" * depth
    name = BODY_JOINT_NAMES[k]
    if k == 0:
        lines = [f"ROOT {name}", "{", "\tOFFSET 0.000000 0.000000 0.000000", f"\tCHANNELS 6 {CHANNELS_ROOT}"]
    else:
        off = rest[k] - rest[parents[k]]
        lines = [f"{pad}JOINT {name}", f"{pad}{{", f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}",
                 f"{pad}\tCHANNELS 3 {CHANNELS_JOINT}"]
    if children[k]:
        for c in children[k]:
            lines += _hierarchy(c, depth + 1, rest, parents, children)
    else:
        end = 0.5 * (rest[k] - rest[parents[k]]) if k else np.array([0.0, 10.0, 0.0])
        lines += [f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {end[0]:.6f} {end[1]:.6f} {end[2]:.6f}", f"{pad}\t}}"]
    lines.append(f"{pad}}}")
    return lines


def _hierarchy_order(k: int, children: dict[int, list[int]]) -> list[int]:
    """Joint ``k`` and its subtree in the order they appear in the hierarchy (depth first)."""
    order = [k]
    for c in children[k]:
        order += _hierarchy_order(c, children)
    return order


def write_bvh(path: str | Path, text: str) -> Path:
    """Write BVH text atomically (temporary file + rename; usual umask permissions)."""
    return atomic_write_text(path, text, encoding="ascii")
