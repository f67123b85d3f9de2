"""How far a character's retargeted pose is from the toolkit's forward kinematics of the clip.

Two references, both from :func:`b2f.motion.fk.forward_kinematics` on the clip's own rotations:

* ``fk``: the SMPL-X rest skeleton, scaled by the retarget's root scale (leg-length ratio);
  differences include the character's other proportions (hip width, arm length, neck);
* ``fk_bone_lengths``: the SMPL-X rest skeleton with each bone resized to the character's length
  (SMPL-X's bone directions, the character's lengths): what is left is the retargeting's own error.

Errors are per joint and frame, pelvis-relative positions, in % of the character's height.
"""

from __future__ import annotations

import numpy as np
import torch

from b2f.motion.fk import forward_kinematics
from b2f.motion.skeleton import BODY_JOINT_NAMES, Skeleton, default_skeleton
from render.character.pose import pose_character
from render.character.rig import CharacterRig


def _fk(skeleton: Skeleton, root_orient, body_pose, trans) -> np.ndarray:
    with torch.no_grad():
        fk = forward_kinematics(skeleton, root_orient, body_pose, trans, dtype=torch.float64)
    return fk.positions.numpy()[:, skeleton.indices(BODY_JOINT_NAMES)]


def pose_errors(rig: CharacterRig, root_orient: np.ndarray, body_pose: np.ndarray, trans: np.ndarray) -> dict[str, float]:
    """``{fk_mean, fk_p95, fk_max, fk_bone_lengths_mean, ..._p95, ..._max}`` in % of height."""
    sk = default_skeleton()
    idx = sk.indices(BODY_JOINT_NAMES)
    pose = pose_character(rig.character, rig.skeleton, root_orient, body_pose, trans)
    mapped = [k for k, j in enumerate(rig.skeleton.joints) if j >= 0]
    pc = pose.positions[:, [rig.skeleton.joints[k] for k in mapped]]
    pf = _fk(sk, root_orient, body_pose, trans)
    # the SMPL-X skeleton with the character's bone lengths (mapped chains; others keep SMPL-X's)
    parents = [-1] + [idx.index(int(sk.parents[i])) for i in idx[1:]]
    rest = sk.rest_joints[idx]
    char_rest = rig.character.joint_rest
    new = rest.copy()
    for k in range(1, 22):
        p = parents[k]
        j, jp = rig.skeleton.joints[k], rig.skeleton.joints[p]
        d = rest[k] - rest[p]
        length = np.linalg.norm(char_rest[j] - char_rest[jp]) if j >= 0 and jp >= 0 else np.linalg.norm(d)
        new[k] = new[p] + d / max(np.linalg.norm(d), 1e-9) * length
    names = sk.names
    rest_all = sk.rest_joints.copy()
    rest_all[idx] = new
    pb = _fk(Skeleton(names=names, parents=sk.parents, rest_joints=rest_all), root_orient, body_pose, trans)
    h = rig.character.height_m
    out: dict[str, float] = {}
    for label, ref, scale in (("fk", pf, pose.root_scale), ("fk_bone_lengths", pb, 1.0)):
        r = ref[:, mapped]
        e = np.linalg.norm((pc - pc[:, :1]) - scale * (r - r[:, :1]), axis=-1) / h * 100
        out[f"{label}_mean"], out[f"{label}_p95"], out[f"{label}_max"] = float(e.mean()), float(np.percentile(e, 95)), float(e.max())
    return out
