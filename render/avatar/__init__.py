"""The embedded procedural avatar: a body on the SMPL-X skeleton plus an ARKit face rig.

:class:`Avatar` is one mesh of fixed topology (faces and vertex colours never change);
:meth:`Avatar.vertices` poses it for one frame. :class:`AvatarMotion` wraps a whole clip with
``n_frames`` and ``frame(i)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2f.arkit.names import N_ARKIT
from b2f.motion.skeleton import Skeleton
from render.avatar.body import build_body
from render.avatar.face import FaceRig
from render.avatar.face_surface import EYE_Y, head_surface_z
from render.avatar.geometry import NormalSolver
from render.config import RenderConfig

__all__ = ["Avatar", "AvatarMotion", "FaceRig", "HEAD_SCALE"]

#: the stylised head is a little larger than life so the face reads at study resolution
HEAD_SCALE = 1.08


class Avatar:
    """Body pieces rigidly attached to skeleton joints plus the face rig on the head joint.

    Parameters
    ----------
    skeleton : the SMPL-X kinematic tree (at least the 22 body joints, by name).
    config : colours.
    """

    def __init__(self, skeleton: Skeleton, config: RenderConfig) -> None:
        self.skeleton = skeleton
        self.body = build_body(skeleton, config)
        self.face = FaceRig(config.skin, config.hair)
        self.head_joint = skeleton.index("head")
        self.head_offset = self._head_offset(skeleton)
        nb = self.body.part.n_vertices
        self.n_body_vertices = nb
        self.faces = np.concatenate([self.body.part.faces, self.face.faces + nb]).astype(np.int32)
        self.colors = np.concatenate([self.body.part.colors, self.face.colors]).astype(np.float32)
        self.n_vertices = nb + self.face.n_vertices
        #: ``(N,)`` the head's vertices (head piece and face rig): what the close-up camera sees
        self.head_mask = np.concatenate([self.body.joint_of_vertex == self.head_joint, np.ones(self.face.n_vertices, bool)])
        # rigid body pieces: rest normals rotate with their joint; the face's are recomputed
        # only when its weights change
        self._body_normals = NormalSolver(self.body.part.faces, nb)(self.body.part.vertices).astype(np.float64)
        self._face_normals = NormalSolver(self.face.faces, self.face.n_vertices)
        self._face_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def _face_local(self, arkit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled head-frame face vertices and normals, cached per weight vector (a static face
        is built once)."""
        key = np.asarray(arkit, dtype=np.float32).tobytes()
        hit = self._face_cache.get(key)
        if hit is None:
            v = HEAD_SCALE * self.face.vertices(arkit).astype(np.float64)
            hit = (v, self._face_normals(v).astype(np.float64))
            if len(self._face_cache) >= 4:  # both sides of a pair alternate through one avatar
                self._face_cache.pop(next(iter(self._face_cache)))
            self._face_cache[key] = hit
        return hit

    @staticmethod
    def _head_offset(skeleton: Skeleton) -> np.ndarray:
        """Head-centre position in the head joint's rest frame (from the eye joints if any)."""
        rest = skeleton.rest_joints
        head = rest[skeleton.index("head")]
        eyes = [n for n in ("left_eye_smplhf", "right_eye_smplhf") if n in skeleton.names]
        if len(eyes) == 2:
            mid = rest[skeleton.indices(eyes)].mean(axis=0)
            eye_z = float(head_surface_z(np.array(0.036), np.array(EYE_Y))) - 0.0105
            return mid - head - HEAD_SCALE * np.array([0.0, EYE_Y, eye_z])
        return np.array([0.0, 0.078, 0.0])

    def head_transform(self, positions: np.ndarray, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World ``(R (3, 3), centre (3,))`` of the head frame for one frame's FK."""
        r = rotations[self.head_joint]
        return r, positions[self.head_joint] + r @ self.head_offset

    def vertices(self, positions: np.ndarray, rotations: np.ndarray, arkit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posed world vertices and normals, both ``(N, 3)`` float32.

        Parameters
        ----------
        positions : ``(J, 3)`` joint positions (forward kinematics).
        rotations : ``(J, 3, 3)`` joint world rotations.
        arkit : ``(51,)`` ARKit weights in ``ARKIT_NAMES`` order.
        """
        nb = self.n_body_vertices
        verts = np.empty((self.n_vertices, 3), dtype=np.float32)
        normals = np.empty((self.n_vertices, 3), dtype=np.float32)
        rot = rotations[self.body.joint_of_vertex]  # (Nb, 3, 3)
        verts[:nb] = np.einsum("nab,nb->na", rot, self.body.local) + positions[self.body.joint_of_vertex]
        normals[:nb] = np.einsum("nab,nb->na", rot, self._body_normals)
        r, c = self.head_transform(positions, rotations)
        fv, fn = self._face_local(arkit)
        verts[nb:] = fv @ r.T + c
        normals[nb:] = fn @ r.T
        return verts, normals


@dataclass
class AvatarMotion:
    """A clip for the avatar: FK of the body and one ARKit row per frame.

    Attributes
    ----------
    avatar : the avatar.
    positions : ``(T, J, 3)`` joint positions.
    rotations : ``(T, J, 3, 3)`` joint world rotations.
    arkit : ``(T, 51)`` ARKit weights.
    """

    avatar: Avatar
    positions: np.ndarray
    rotations: np.ndarray
    arkit: np.ndarray

    def __post_init__(self) -> None:
        t = len(self.positions)
        if self.rotations.shape[0] != t or self.arkit.shape != (t, N_ARKIT):
            raise ValueError(
                f"avatar motion: {t} body frames but rotations {self.rotations.shape}, arkit {self.arkit.shape}"
            )

    @property
    def n_frames(self) -> int:
        return len(self.positions)

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and normals ``(N, 3)`` of frame ``i``."""
        return self.avatar.vertices(self.positions[i], self.rotations[i], self.arkit[i])

    def head_center(self, i: int) -> np.ndarray:
        """World position ``(3,)`` of the head centre at frame ``i``."""
        return self.avatar.head_transform(self.positions[i], self.rotations[i])[1]

    @property
    def faces(self) -> np.ndarray:
        return self.avatar.faces

    @property
    def colors(self) -> np.ndarray:
        return self.avatar.colors

    @property
    def head_mask(self) -> np.ndarray:
        return self.avatar.head_mask

    @property
    def skeleton(self):
        return self.avatar.skeleton
