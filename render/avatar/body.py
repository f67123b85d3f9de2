"""The procedural body: rigid shaded pieces attached to SMPL-X skeleton joints.

Each piece is built around the rest skeleton (where every joint's world rotation is the
identity, as in SMPL-X) and stored in its joint's frame, so a posed vertex is
``R_j @ (v_rest - rest_j) + p_j`` with the joint's forward-kinematics transform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2f.motion.skeleton import Skeleton
from render.avatar.geometry import Part, ellipsoid, limb, merge
from render.config import RenderConfig


@dataclass
class BodyMesh:
    """The merged body.

    Attributes
    ----------
    part : the merged mesh in rest coordinates.
    joint_of_vertex : ``(N,)`` joint index each vertex is rigidly attached to.
    local : ``(N, 3)`` vertices in their joint's rest frame (``v_rest - rest_joint``).
    """

    part: Part
    joint_of_vertex: np.ndarray
    local: np.ndarray

    def pose(self, positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """Posed vertices ``(N, 3)`` from joint ``positions (J, 3)`` and ``rotations (J, 3, 3)``."""
        j = self.joint_of_vertex
        return np.einsum("nab,nb->na", rotations[j], self.local) + positions[j]


def _frame(x_axis: np.ndarray, up_hint=(0.0, 1.0, 0.0)) -> np.ndarray:
    x = x_axis / np.linalg.norm(x_axis)
    z = np.cross(x, np.asarray(up_hint, float))
    if np.linalg.norm(z) < 1e-6:
        z = np.cross(x, [0.0, 0.0, 1.0])
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return np.stack([x, y, z], 1)


def build_body(skeleton: Skeleton, config: RenderConfig) -> BodyMesh:
    """Shaded limbs, torso, hands and shoes for ``skeleton`` (needs its 22 body joints)."""
    rest = skeleton.rest_joints.astype(np.float64)

    def p(name: str) -> np.ndarray:
        return rest[skeleton.index(name)]

    pieces: list[tuple[str, Part]] = []
    shirt, trousers, skin, shoes = config.shirt, config.trousers, config.skin, config.shoes

    def add(joint: str, part: Part) -> None:
        pieces.append((joint, part))

    # torso
    add("pelvis", ellipsoid(p("pelvis") + (0, -0.035, -0.005), (0.145, 0.095, 0.100), trousers, 10, 16))
    add("pelvis", limb(p("left_hip"), p("right_hip"), 0.085, 0.085, trousers))
    # a flattened, tapered torso in two overlapping pieces so it bends at the spine
    add("spine1", limb(p("pelvis") + (0, 0.02, 0), p("spine2") + (0, 0.03, 0.01), 0.135, 0.140, shirt, 16, 4, 4, depth=0.72))
    add("spine3", limb(p("spine2") + (0, -0.02, 0.01), p("spine3") + (0, 0.055, 0.0), 0.145, 0.165, shirt, 16, 4, 5, depth=0.68, cap_b=0.55))
    add("neck", limb(p("neck") + (0, -0.02, 0), p("head") + (0, 0.02, 0.0), 0.050, 0.045, skin))
    for side in ("left", "right"):
        sgn = 1.0 if side == "left" else -1.0
        add(f"{side}_collar", limb(p(f"{side}_collar"), p(f"{side}_shoulder"), 0.062, 0.058, shirt))
        add(f"{side}_shoulder", limb(p(f"{side}_shoulder"), p(f"{side}_elbow"), 0.052, 0.043, shirt))
        add(f"{side}_elbow", limb(p(f"{side}_elbow"), p(f"{side}_wrist"), 0.040, 0.031, skin))
        # a mitten hand along the forearm, palm down in the rest T-pose, with a thumb
        wrist = p(f"{side}_wrist")
        along = wrist - p(f"{side}_elbow")
        along /= np.linalg.norm(along)
        frame = _frame(along)
        add(f"{side}_wrist", ellipsoid(wrist + 0.075 * along, (0.070, 0.021, 0.043), skin, 8, 12, rotation=frame))
        thumb_a = wrist + 0.035 * along + frame[:, 2] * 0.030 * sgn
        thumb_b = thumb_a + 0.045 * along + frame[:, 2] * 0.022 * sgn
        add(f"{side}_wrist", limb(thumb_a, thumb_b, 0.013, 0.011, skin, n_ring=8, n_seg=2, n_cap=2))
        add(f"{side}_hip", limb(p(f"{side}_hip"), p(f"{side}_knee"), 0.078, 0.056, trousers))
        add(f"{side}_knee", limb(p(f"{side}_knee"), p(f"{side}_ankle"), 0.053, 0.040, trousers))
        ankle, foot = p(f"{side}_ankle"), p(f"{side}_foot")
        shoe_c = np.array([0.5 * (ankle[0] + foot[0]), foot[1] - 0.008, 0.5 * (ankle[2] + foot[2]) + 0.035])
        add(f"{side}_ankle", ellipsoid(shoe_c, (0.050, 0.042, 0.118), shoes, 8, 14))

    merged, slices = merge([part for _, part in pieces])
    joint_of_vertex = np.empty(merged.n_vertices, dtype=np.int64)
    for (joint, _), sl in zip(pieces, slices, strict=False):
        joint_of_vertex[sl] = skeleton.index(joint)
    local = merged.vertices.astype(np.float64) - rest[joint_of_vertex]
    return BodyMesh(part=merged, joint_of_vertex=joint_of_vertex, local=local)
