"""Retargeting a source skeleton's motion onto the SMPL-X body through the rest pose.

For every SMPL-X body joint ``j`` driven by source joint ``s``:

1. **Rest alignment** ``A_j``: the rotation taking SMPL-X's rest bone direction(s) ``j -> child``
   onto the source's rest bone direction(s) ``s -> s(child)``. Several children (pelvis, spine3)
   fix it whole (a least-squares Kabsch fit); one child fixes only its direction, so ``A_j`` is the
   parent's alignment turned by the smallest swing that lays the bone on the source's (the twist
   about the bone is carried down the chain; a rig whose local axes all run along its bones, as
   Bandai's, keeps its head facing forward), and where that bone points opposite SMPL-X's at rest
   the twist is the one that keeps the joint's local rotations closest to rest over the clip. It
   absorbs T- vs A-pose, bones along any axis and the source's facing; with the same rest pose it
   is the identity.
2. **Source rotation relative to rest** ``D_s(t) = G_s(t) G_s(rest)^-1`` (``G_s(rest)`` is the
   identity in BVH, whose rest pose is the all-zero pose).
3. **Residual swing** ``S_j(t)``: the smallest rotation taking ``D_s(t)`` applied to the source's
   rest bone direction(s) onto the actual source bone direction(s) at ``t``. It is the identity
   when ``s(child)`` is ``s``'s own child and corrects for source joints the map skips (CMU's
   ``Neck1``, Bandai's missing ``spine2``).
4. SMPL-X world rotation ``W_j(t) = S_j(t) D_s(t) A_j``, local rotation ``W_parent^T W_j``.

So the SMPL-X body takes the source's pose (bone directions and twists), not its bone lengths.
A joint whose SMPL-X child is driven by nothing but whose source joint ends in an ``End Site``
(Second Life's ``lFoot``, a rig without toes) lays that child's bone on the End Site: the foot
points where the source's foot points (without it, a toeless rig's feet came out twisted by the
alignment chain, 17-36 degrees). Other joints without a child in the map (head, wrists, toes)
take ``D_s(t) A_parent``; SMPL-X joints
driven by nothing keep the identity local rotation. The root trajectory is the source pelvis
scaled by the leg-length ratio (SMPL-X / source), so strides keep their length relative to the
legs, then shifted vertically so SMPL-X's ankle/toe joints reach the source's (scaled) lowest
foot height (10th percentile over frames): the feet stay on the ground.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from b2f.mocap.conventions import JointMap
from b2f.motion.skeleton import BODY_JOINT_NAMES, Skeleton, default_skeleton

logger = logging.getLogger(__name__)

#: a bone shorter than this fraction of the body height counts as zero length
MIN_BONE_FRACTION = 0.01
#: several rest child directions closer than this (|cross| of unit vectors) cannot fix a rotation
DEGENERATE_CROSS = 0.05
#: percentile over frames of the lowest foot joint used to match the ground
GROUND_PERCENTILE = 10.0
#: a source rest bone this close to opposite SMPL-X's (cosine) leaves its twist to the motion
ANTIPARALLEL_COS = -0.8
#: an End Site leads a childless joint's bone only within this cosine of where the bone points
#: already (60 degrees): an End Site placed elsewhere (at the heel, straight down) is ignored
END_SITE_MIN_COS = 0.5


@dataclass
class RetargetResult:
    """SMPL-X body motion.

    Attributes
    ----------
    root_orient : ``(N, 3)`` pelvis axis-angle in world (y up).
    body_pose : ``(N, 21, 3)`` local axis-angles of body joints 1..21.
    trans : ``(N, 3)`` root translation, metres (``pelvis = rest pelvis + trans``).
    root_scale : the leg-length ratio applied to the source pelvis trajectory.
    """

    root_orient: np.ndarray
    body_pose: np.ndarray
    trans: np.ndarray
    root_scale: float


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` taking unit vectors ``a (..., 3)`` onto ``b (..., 3)``."""
    a, b = np.broadcast_arrays(_unit(a), _unit(b))
    v = np.cross(a, b)
    c = (a * b).sum(-1)
    # antiparallel: rotate pi about any axis perpendicular to a
    anti = c < -1.0 + 1e-9
    if anti.any():
        helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        axis = _unit(np.cross(a, helper))
        v = np.where(anti[..., None], axis, v)
    k = np.zeros(v.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k[..., 1, 0], k[..., 2, 0], k[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    factor = np.where(anti, 1.0, 1.0 / np.maximum(1.0 + c, 1e-12))[..., None, None]
    r = np.eye(3) + np.where(anti[..., None, None], 0.0, k) + factor * (k @ k)
    return r


def kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` minimising ``sum_k |R a_k - b_k|^2`` for ``a, b (..., K, 3)``."""
    if a.shape[-2] == 1:
        return shortest_arc(a[..., 0, :], b[..., 0, :])
    m = np.einsum("...ki,...kj->...ij", b, a)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def _degenerate(dirs: np.ndarray) -> bool:
    """Whether unit vectors ``dirs (K, 3)`` (K >= 2) are all (anti)parallel."""
    k = dirs.shape[0]
    return k >= 2 and max(np.linalg.norm(np.cross(dirs[i], dirs[m])) for i in range(k) for m in range(i + 1, k)) < DEGENERATE_CROSS


def _targets(j: int, children: dict[int, list[int]], src: tuple[int, ...], rest: np.ndarray, min_len: float) -> list[int]:
    """Nearest SMPL-X descendants of ``j`` (one per branch) driven by a source joint away from
    ``j``'s source joint."""
    out: list[int] = []
    stack = list(reversed(children[j]))
    while stack:
        c = stack.pop()
        if src[c] >= 0 and np.linalg.norm(rest[src[c]] - rest[src[j]]) > min_len:
            out.append(c)
        else:  # not driven, or at the same place as j: look further down this branch
            stack += list(reversed(children[c]))
    return out


def _ancestor_alignment(j: int, parents: list[int], align: dict[int, np.ndarray]) -> np.ndarray:
    """The rest alignment of ``j``'s nearest aligned ancestor (the identity at the root)."""
    up = parents[j]
    while up >= 0 and up not in align:
        up = parents[up]
    return align.get(up, np.eye(3))


def _least_twist(parent_world: np.ndarray, world: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The twist ``R_axis(theta)`` (``(3, 3)``, about the SMPL-X rest bone ``axis``) that brings the
    local rotations ``parent_world^T world R_axis(theta)`` over all frames closest to the identity
    (maximises their summed trace, in closed form)."""
    m = np.einsum("nba,nbc->ac", parent_world, world)  # sum over frames of W_p^T W_j
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    theta = np.arctan2(np.trace(m @ k), np.trace(m) - axis @ m @ axis)
    return Rotation.from_rotvec(theta * axis).as_matrix()


def leg_length(positions: np.ndarray, hip: int, knee: int, ankle: int) -> float:
    """``|hip - knee| + |knee - ankle|`` of rest ``positions (J, 3)``."""
    return float(np.linalg.norm(positions[hip] - positions[knee]) + np.linalg.norm(positions[knee] - positions[ankle]))


def smplx_leg_length(skeleton: Skeleton | None = None) -> float:
    """Mean hip-knee-ankle length (metres) of the SMPL-X rest skeleton."""
    skeleton = default_skeleton() if skeleton is None else skeleton
    rest = skeleton.rest_joints
    return float(np.mean([
        leg_length(rest, *(skeleton.index(f"{side}_{p}") for p in ("hip", "knee", "ankle"))) for side in ("left", "right")
    ]))  # fmt: skip


def retarget(
    rel_rot: np.ndarray,
    positions: np.ndarray,
    rest: np.ndarray,
    joint_map: JointMap,
    height: float,
    skeleton: Skeleton | None = None,
    scale_root: bool = True,
    end_sites: np.ndarray | None = None,
) -> RetargetResult:
    """Source motion (metres, y up) -> SMPL-X body motion.

    Parameters
    ----------
    rel_rot : ``(N, J, 3, 3)`` source world rotations relative to the rest pose.
    positions : ``(N, J, 3)`` source world joint positions.
    rest : ``(J, 3)`` source rest joint positions.
    joint_map : SMPL-X body joint -> source joint.
    height : source body height (metres), the scale for "zero-length" bones.
    skeleton : SMPL-X rest skeleton (default: the embedded one).
    scale_root : scale the pelvis trajectory by the leg-length ratio.
    end_sites : ``(J, 3)`` rest offset of each source joint's ``End Site`` (metres, y up; NaN
        where it has none): the bone direction of a joint whose SMPL-X child is not driven.
    """
    skeleton = default_skeleton() if skeleton is None else skeleton
    idx, srest, parents, children = _body_tree(skeleton)
    src = joint_map.source
    n, min_len = rel_rot.shape[0], MIN_BONE_FRACTION * height
    world = np.empty((n, len(idx), 3, 3))
    align: dict[int, np.ndarray] = {}
    for j in range(len(idx)):
        s = src[j]
        if s < 0:
            world[:, j] = world[:, parents[j]]
            continue
        a_up = _ancestor_alignment(j, parents, align)
        tg = _targets(j, children, src, rest, min_len)
        d_smplx = _unit(srest[tg] - srest[j])  # (K, 3)
        if tg:
            r_src = _unit(rest[[src[t] for t in tg]] - rest[s])  # (K, 3) rest directions
            dirs = _unit(positions[:, [src[t] for t in tg]] - positions[:, s : s + 1])  # (N, K, 3)
            if _degenerate(r_src):  # rest pose cannot orient this joint: use the first frame
                logger.info("joint %s: degenerate rest directions, aligned on frame 0", BODY_JOINT_NAMES[j])
                r_src = np.einsum("ba,kb->ka", rel_rot[0, s], dirs[0])
            predicted = np.einsum("nab,kb->nka", rel_rot[:, s], r_src)  # (N, K, 3)
            swing = kabsch(predicted, dirs)  # (N, 3, 3)
            if len(tg) > 1:  # several bones: the rest directions fix the whole frame
                align[j] = kabsch(d_smplx, r_src)
            else:  # one bone fixes only its direction: carry the twist down from the parent
                parent_world = world[:, parents[j]] if j > 0 else np.broadcast_to(np.eye(3), swing.shape)
                align[j] = _single_bone_alignment(j, a_up, d_smplx[0], r_src[0], parent_world, swing @ rel_rot[:, s])
            world[:, j] = swing @ rel_rot[:, s] @ align[j]
        else:  # no driven child: the End Site, if it gives the bone's direction, or the parent's alignment
            align[j] = _end_site_alignment(j, s, a_up, children, srest, end_sites, min_len)
            world[:, j] = rel_rot[:, s] @ align[j]
    return _result(world, parents, rest, srest, src, positions, scale_root)


def _result(world: np.ndarray, parents: list[int], rest: np.ndarray, srest: np.ndarray, src: np.ndarray,
            positions: np.ndarray, scale_root: bool) -> RetargetResult:
    """SMPL-X rotations from the body's world rotations ``(N, 22, 3, 3)``, and its root path
    (scaled by the leg-length ratio when ``scale_root``, feet on the source's ground)."""
    n, joints = world.shape[:2]
    local = np.einsum("nkba,nkbc->nkac", world[:, parents[1:]], world[:, 1:])  # W_p^T W_j
    root_orient = Rotation.from_matrix(world[:, 0]).as_rotvec()
    body_pose = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec().reshape(n, joints - 1, 3)
    scale = _root_scale(rest, srest, src) if scale_root else 1.0
    trans = scale * positions[:, src[0]] - srest[0]
    trans[:, 1] += _ground_shift(world, srest, parents, trans, scale * positions, src)
    return RetargetResult(root_orient=root_orient, body_pose=body_pose, trans=trans, root_scale=scale)


def _body_tree(skeleton: Skeleton) -> tuple[list[int], np.ndarray, list[int], dict[int, list[int]]]:
    """The 22 body joints of ``skeleton``: indices, rest positions ``(22, 3)``, parents, children."""
    idx = skeleton.indices(BODY_JOINT_NAMES)
    parents = [-1] + [idx.index(int(skeleton.parents[i])) for i in idx[1:]]
    children: dict[int, list[int]] = {k: [] for k in range(len(idx))}
    for k, p in enumerate(parents[1:], 1):
        children[p].append(k)
    return idx, skeleton.rest_joints[idx], parents, children


def _single_bone_alignment(j: int, a_up: np.ndarray, d_smplx: np.ndarray, r_src: np.ndarray,
                           parent_world: np.ndarray, swung: np.ndarray) -> np.ndarray:
    """Rest alignment of joint ``j`` with one bone: its direction from the rest poses, the twist
    carried down from the parent (or, for a bone opposite to SMPL-X's, set from the motion)."""
    moved = a_up @ d_smplx
    align = shortest_arc(moved, r_src) @ a_up
    if float(moved @ r_src) < ANTIPARALLEL_COS:  # twist undetermined: from the motion
        align = align @ _least_twist(parent_world, swung @ align, d_smplx)
        logger.info("joint %s: rest bone opposite to SMPL-X's, twist set from the motion", BODY_JOINT_NAMES[j])
    return align


def _end_site_alignment(j: int, s: int, a_up: np.ndarray, children: dict[int, list[int]], srest: np.ndarray,
                        end_sites: np.ndarray | None, min_len: float) -> np.ndarray:
    """Rest alignment of a joint ``j`` (source joint ``s``) none of whose SMPL-X descendants is
    driven: its first child's bone laid on ``s``'s End Site (the End Site moves rigidly with
    ``s``, so no residual swing), or ``a_up`` where there is no usable End Site."""
    if end_sites is None or not children[j] or not np.isfinite(end_sites[s]).all():
        return a_up
    if np.linalg.norm(end_sites[s]) < min_len:
        return a_up
    moved = a_up @ _unit(srest[children[j][0]] - srest[j])
    lead = _unit(end_sites[s])
    if float(moved @ lead) < END_SITE_MIN_COS:
        return a_up
    return shortest_arc(moved, lead) @ a_up


def _root_scale(rest: np.ndarray, srest: np.ndarray, src: np.ndarray) -> float:
    """SMPL-X's mean leg length over the source's: the pelvis trajectory's scale."""
    names = {n_: k for k, n_ in enumerate(BODY_JOINT_NAMES)}
    legs_s, legs_x = [], []
    for side in ("left", "right"):
        h, k_, a_ = (names[f"{side}_{p}"] for p in ("hip", "knee", "ankle"))
        legs_s.append(leg_length(rest, src[h], src[k_], src[a_]))
        legs_x.append(leg_length(srest, h, k_, a_))
    return float(np.mean(legs_x) / max(np.mean(legs_s), 1e-9))


def _ground_shift(world, srest, parents, trans, positions, src) -> float:
    """Vertical shift that puts SMPL-X's feet where the (scaled) source's are: the difference of
    the 10th percentiles over frames of the lowest ankle/toe joint."""
    pos = np.empty(world.shape[:2] + (3,))
    pos[:, 0] = srest[0] + trans
    for k in range(1, len(parents)):
        pos[:, k] = pos[:, parents[k]] + world[:, parents[k]] @ (srest[k] - srest[parents[k]])
    feet = [BODY_JOINT_NAMES.index(f"{s}_{p}") for s in ("left", "right") for p in ("ankle", "foot")]
    feet = [k for k in feet if src[k] >= 0]
    ours = np.percentile(pos[:, feet, 1].min(axis=1), GROUND_PERCENTILE)
    theirs = np.percentile(positions[:, [src[k] for k in feet], 1].min(axis=1), GROUND_PERCENTILE)
    return float(theirs - ours)
