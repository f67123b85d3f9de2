"""An SMPL-X body motion on a character's skeleton: retargeting through both rest poses.

The BVH importer's retargeting (:func:`b2f.mocap.retarget.retarget`) is run in the other
direction: the *source* is the SMPL-X body (forward kinematics of the clip), the *target* a
22-joint SMPL-X tree whose rest joints are the character's mapped joints in its rest pose
(T-pose, A-pose, any bone axes, any facing). Per-joint rest alignment, residual swing, and the
root trajectory scaled by the leg-length ratio (feet kept on the ground) all come from there.
The target's world rotations are the character joints' rotations relative to rest; joints the
map leaves out (twist bones, fingers, the SMPL-X joints a character lacks) follow their parent,
so the character keeps its own bone lengths. Eyes turn with ``eyeLook*``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from b2f.arkit.names import ARKIT_INDEX
from b2f.mocap.cache import load_any_clip
from b2f.mocap.conventions import JointMap
from b2f.mocap.retarget import retarget
from b2f.motion.fk import forward_kinematics
from b2f.motion.skeleton import BODY_JOINT_NAMES, Skeleton, default_skeleton
from contracts.face import FPS
from render.character.mapping import SkeletonMap
from render.character.model import Character
from render.character.rig import load_rig
from render.motion import BodyMotion

#: eye rotation (degrees) at a full ``eyeLook*`` weight: in/out, up, down
EYE_YAW_DEG, EYE_UP_DEG, EYE_DOWN_DEG = 30.0, 25.0, 30.0


@dataclass
class CharacterPose:
    """A clip on the character.

    Attributes
    ----------
    rotations : ``(T, J, 3, 3)`` rest-relative world rotation of each character joint.
    positions : ``(T, J, 3)`` world position of each character joint.
    smplx_positions : ``(T, 22, 3)`` the character's positions of the SMPL-X body joints
        (a mapped joint's own position; an unmapped one on the character's collapsed chain).
    smplx_rotations : ``(T, 22, 3, 3)`` the same joints' rotations in SMPL-X's frame (identity
        at SMPL-X's rest pose: forward +z, up +y), for the cameras.
    root_scale : leg-length ratio (character / SMPL-X) applied to the root trajectory.
    """

    rotations: np.ndarray
    positions: np.ndarray
    smplx_positions: np.ndarray
    smplx_rotations: np.ndarray
    root_scale: float


def _target_skeleton(character: Character, skel_map: SkeletonMap, source: Skeleton) -> Skeleton:
    idx = source.indices(BODY_JOINT_NAMES)
    parents = np.array([-1] + [idx.index(int(source.parents[i])) for i in idx[1:]], np.int64)
    rest = np.zeros((22, 3))
    for k, j in enumerate(skel_map.joints):
        rest[k] = character.joint_rest[j] if j >= 0 else rest[parents[k]]
    return Skeleton(names=BODY_JOINT_NAMES, parents=parents, rest_joints=rest)


def _world(root_orient: np.ndarray, body_pose: np.ndarray, parents: np.ndarray) -> np.ndarray:
    n = len(root_orient)
    local = np.concatenate([root_orient[:, None], body_pose], 1).reshape(-1, 3)
    local = Rotation.from_rotvec(local).as_matrix().reshape(n, 22, 3, 3)
    world = np.empty_like(local)
    world[:, 0] = local[:, 0]
    for k in range(1, 22):
        world[:, k] = world[:, parents[k]] @ local[:, k]
    return world


def _gaze(arkit: np.ndarray, side: str) -> np.ndarray:
    """``(T, 3, 3)`` eye rotations in SMPL-X's head frame from ARKit weights ``(T, 51)``."""
    s = "Left" if side == "left" else "Right"
    w = {k: arkit[:, ARKIT_INDEX[f"eyeLook{k}{s}"]] for k in ("In", "Out", "Up", "Down")}
    out_sign = 1.0 if side == "left" else -1.0  # the character's left is +x
    yaw = np.radians(EYE_YAW_DEG) * out_sign * (w["Out"] - w["In"])
    pitch = np.radians(EYE_UP_DEG) * w["Up"] - np.radians(EYE_DOWN_DEG) * w["Down"]
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(-pitch), np.sin(-pitch)
    ry = np.zeros((len(yaw), 3, 3))
    ry[:, 0, 0], ry[:, 0, 2], ry[:, 1, 1], ry[:, 2, 0], ry[:, 2, 2] = cy, sy, 1, -sy, cy
    rx = np.zeros_like(ry)
    rx[:, 0, 0], rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = 1, cp, -sp, sp, cp
    return ry @ rx


def pose_character(
    character: Character,
    skel_map: SkeletonMap,
    root_orient: np.ndarray,
    body_pose: np.ndarray,
    trans: np.ndarray,
    arkit: np.ndarray | None = None,
    skeleton: Skeleton | None = None,
) -> CharacterPose:
    """Retarget an SMPL-X body motion (``(T, 3)``, ``(T, 21, 3)``, ``(T, 3)``) onto ``character``.

    ``arkit (T, 51)`` turns the eye joints (when mapped); ``skeleton`` is the SMPL-X rest
    skeleton of the clip (default: the embedded one).
    """
    source = default_skeleton() if skeleton is None else skeleton
    idx = source.indices(BODY_JOINT_NAMES)
    with torch.no_grad():
        fk = forward_kinematics(source, root_orient, np.asarray(body_pose).reshape(-1, 21, 3), trans, dtype=torch.float64)
    pos = fk.positions.numpy()[:, idx]
    rot = fk.rotations.numpy()[:, idx]
    src_rest = source.rest_joints[idx]
    height = float(np.ptp(src_rest[:, 1])) + 0.2
    target = _target_skeleton(character, skel_map, source)
    jm = JointMap(convention="smplx", source=tuple(k if j >= 0 else -1 for k, j in enumerate(skel_map.joints)))
    res = retarget(rot, pos, src_rest, jm, height, skeleton=target)
    world = _world(res.root_orient, res.body_pose, target.parents)  # (T, 22, 3, 3) rest-relative
    rest = retarget(np.tile(np.eye(3), (1, 22, 1, 1)), src_rest[None], src_rest, jm, height, skeleton=target)
    align = _world(rest.root_orient, rest.body_pose, target.parents)[0]  # character rest -> SMPL-X rest
    # the head has no mapped child: the importer gives it the neck's alignment, which tilts the
    # face by the difference of the neck bones; a character's head is modelled looking ahead,
    # so align it by the body's facing (the pelvis alignment's turn about the vertical) instead
    head_k = BODY_JOINT_NAMES.index("head")
    align[head_k] = _yaw_only(align[0])
    world[:, head_k] = rot[:, head_k] @ align[head_k]
    smplx_rot = world @ np.swapaxes(align, -1, -2)[None]

    gaze = {}
    if arkit is not None:
        a_head = align[head_k]
        for side, j in zip(("left", "right"), skel_map.eyes, strict=True):
            if j >= 0:
                gaze[j] = a_head.T @ _gaze(np.asarray(arkit, np.float64), side) @ a_head
    rots, poss = _character_joints(character, skel_map, world, res.trans, gaze)
    collapsed = _smplx_positions(skel_map, target, world, poss)
    return CharacterPose(rotations=rots, positions=poss, smplx_positions=collapsed,
                         smplx_rotations=smplx_rot, root_scale=res.root_scale)


def _character_joints(character: Character, skel_map: SkeletonMap, world: np.ndarray, trans: np.ndarray,
                      gaze: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Every character joint's rotations ``(T, J, 3, 3)`` and positions ``(T, J, 3)``: mapped joints
    from ``world``, unmapped ones following their parent, eyes turned by ``gaze``."""
    n_t, n_j = len(world), character.n_joints
    of_joint = {j: k for k, j in enumerate(skel_map.joints) if j >= 0}
    pelvis = skel_map.joints[0]
    below = _descendants(character.joint_parents, pelvis)
    r_rest = character.joint_rest
    rots = np.empty((n_t, n_j, 3, 3))
    poss = np.empty((n_t, n_j, 3))
    p_pelvis = r_rest[pelvis] + trans
    for j in range(n_j):
        p = character.joint_parents[j]
        if j not in below:
            rots[:, j] = np.eye(3)
            poss[:, j] = r_rest[j] + (p_pelvis - r_rest[pelvis])
            continue
        if j == pelvis:
            rots[:, j], poss[:, j] = world[:, 0], p_pelvis
            continue
        rots[:, j] = world[:, of_joint[j]] if j in of_joint else rots[:, p]
        if j in gaze:
            rots[:, j] = rots[:, p] @ gaze[j]
        poss[:, j] = poss[:, p] + np.einsum("tab,b->ta", rots[:, p], r_rest[j] - r_rest[p])
    return rots, poss


def _smplx_positions(skel_map: SkeletonMap, target: Skeleton, world: np.ndarray, poss: np.ndarray) -> np.ndarray:
    """SMPL-X keyed positions ``(T, 22, 3)``: mapped joints from the character, the others along
    the target chain."""
    collapsed = np.empty((len(world), 22, 3))
    for k in range(22):
        j = skel_map.joints[k]
        if j >= 0:
            collapsed[:, k] = poss[:, j]
        else:
            pk = target.parents[k]
            collapsed[:, k] = collapsed[:, pk] + np.einsum("tab,b->ta", world[:, pk], target.rest_joints[k] - target.rest_joints[pk])
    return collapsed


def _yaw_only(r: np.ndarray) -> np.ndarray:
    """The rotation about +y closest to ``r`` (where it takes +z, on the ground)."""
    f = r[:, 2].copy()
    f[1] = 0.0
    if np.linalg.norm(f) < 1e-6:
        return np.eye(3)
    f /= np.linalg.norm(f)
    return np.array([[f[2], 0.0, f[0]], [0.0, 1.0, 0.0], [-f[0], 0.0, f[2]]])


def _descendants(parents: np.ndarray, root: int) -> set[int]:
    out = {root}
    for j in range(len(parents)):  # parents precede children
        if parents[j] in out:
            out.add(j)
    return out


def pose_arrays(character: Path, body: Path, mapping: Path | None = None, max_frames: int | None = None) -> dict[str, np.ndarray]:
    """``{smplx joint name: (T, 3)}`` world positions (metres, y up) per mapped SMPL-X body joint,
    plus ``fps`` and ``meta_json`` (character hash, skeleton convention, joint map, root scale,
    the clip): what ``b2f character pose`` writes. Compare with the toolkit's forward kinematics
    (``b2f.motion.fk``) of the same clip to check a retarget."""
    rig = load_rig(character, mapping)
    clip = load_any_clip(body)
    motion = BodyMotion.from_clip(clip)
    if max_frames is not None:
        motion = motion.take(np.arange(min(max_frames, motion.n_frames)))
    pose = pose_character(rig.character, rig.skeleton, motion.root_orient, motion.body_pose, motion.trans)
    out: dict[str, np.ndarray] = {}
    for k, name in enumerate(BODY_JOINT_NAMES):
        j = rig.skeleton.joints[k]
        if j >= 0:
            out[name] = pose.positions[:, j].astype(np.float32)
    meta = {"character": str(rig.character.path), "character_sha256": rig.key, "body": str(body),
            "skeleton_convention": rig.skeleton.convention, "joints_mapped": rig.skeleton.named(rig.character),
            "root_scale": pose.root_scale, "height_m": rig.character.height_m, "frames": motion.n_frames}
    out["fps"] = np.array(FPS)
    out["meta_json"] = np.array(json.dumps(meta))
    return out
