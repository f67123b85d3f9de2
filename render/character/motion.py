"""A clip on a character for the renderer: ``n_frames``, ``frame(i)``, ``head_center(i)``,
``head_rotations()``, SMPL-X keyed ``positions`` / ``rotations`` for the cameras, like the
procedural avatar's :class:`render.avatar.AvatarMotion`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2f.motion.skeleton import BODY_JOINT_NAMES
from render.character.pose import pose_character
from render.character.rig import REFERENCE_HEAD_HEIGHT, CharacterRig
from render.character.skinning import skin_transforms
from render.motion import BodyMotion


@dataclass(frozen=True)
class _Names:
    names: tuple[str, ...] = BODY_JOINT_NAMES


def _without_hair(head_mask: np.ndarray | None, parts) -> np.ndarray | None:
    """``head_mask`` less the vertices of material parts named like hair (``None`` if none are)."""
    if head_mask is None or not parts:
        return None
    keep = np.asarray(head_mask, bool).copy()
    hair = [p for p in parts if "hair" in p.name.lower()]
    for p in hair:
        keep[p.vertices] = False
    return keep if hair and keep.any() else None


class CharacterMotion:
    """``body`` with ARKit weights ``arkit (T, 51)`` on ``rig``; the full-body view draws about
    ``body_keep`` of the character's triangles (``body_parts``, ``render.lod``)."""

    def __init__(self, rig: CharacterRig, body: BodyMotion, arkit: np.ndarray, skeleton=None,
                 body_keep: float = 1.0) -> None:
        arkit = np.asarray(arkit, np.float32)
        if arkit.shape != (body.n_frames, rig.face.matrix.shape[0]):
            raise ValueError(f"character side: arkit must be ({body.n_frames}, {rig.face.matrix.shape[0]}), got {arkit.shape}")
        self.rig = rig
        self.pose = pose_character(rig.character, rig.skeleton, body.root_orient, body.body_pose, body.trans,
                                   arkit=arkit, skeleton=skeleton)
        self.positions = self.pose.smplx_positions
        self.rotations = self.pose.smplx_rotations
        self.skeleton = _Names()
        self.faces = rig.character.faces
        ch = rig.character
        # textured parts: the texture is drawn per pixel, the vertex colour is the rest
        self.colors = ch.base_colors if ch.base_colors is not None and ch.parts else ch.colors
        self.parts = ch.parts or None
        self.body_parts = rig.body_view_parts(body_keep) if body_keep < 1.0 else self.parts
        self.double_sided = ch.double_sided
        self.head_mask = rig.head_mask
        # the close-up is sized on the head without its hair parts (long hair would otherwise
        # make the face small: ``render.closeup.head_extent``)
        self.head_fit_mask = _without_hair(rig.head_mask, ch.parts)
        self.morph_weights = np.clip(arkit @ rig.face.matrix, 0.0, 1.0)  # (T, M)
        self.inset_scale = max(0.5, min(3.0, rig.head_height / REFERENCE_HEAD_HEIGHT))
        self._rest = rig.character.joint_rest
        self._head = rig.head_joint

    @property
    def n_frames(self) -> int:
        return len(self.positions)

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and normals ``(V, 3)`` float32 of frame ``i``."""
        s = skin_transforms(self.pose.rotations[i], self.pose.positions[i], self._rest)
        return self.rig.skinner(s, self.morph_weights[i])

    def head_center(self, i: int) -> np.ndarray:
        """World face centre ``(3,)`` at frame ``i``."""
        return self.pose.positions[i, self._head] + self.pose.rotations[i, self._head] @ self.rig.head_offset

    def head_rotations(self) -> np.ndarray:
        """``(T, 3, 3)`` head rotations in SMPL-X's frame (forward = third column)."""
        return self.rotations[:, BODY_JOINT_NAMES.index("head")]
