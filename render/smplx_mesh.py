"""The real SMPL-X mesh from a user's model file: linear blend skinning with the FLAME
expression and jaw applied directly (no ARKit conversion).

Model file (``.npz``, the SMPL-X release schema): ``v_template (V, 3)``, ``f (F, 3)``,
``J_regressor (J, V)``, ``kintree_table (2, J)``, ``weights (V, J)``, ``shapedirs (V, 3, S + E)``
(shape directions first, then expression directions: 300 + 100 in SMPL-X 1.1, 10 + 10 in 1.0),
``posedirs (V, 3, 9 * (J - 1))``. Zero shape (``betas = 0``) unless given.

The forward pass follows the SMPL-X paper: ``v_shaped = T + B_S(beta) + B_E(psi)``, joints
``J = J_regressor @ v_shaped``, ``v_posed = v_shaped + B_P(R)`` with
``B_P = posedirs . vec(R_1.. - I)``, then ``v = sum_j w_j G_j (v_posed - J_j) + trans``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from b2f.motion.fk import forward_kinematics
from b2f.motion.skeleton import Skeleton, load_model_skeleton
from contracts.face import EXPR_DIM, FACE_DIM, expression_of, jaw_of
from render.avatar.geometry import NormalSolver, rgba
from render.motion import BodyMotion

logger = logging.getLogger(__name__)

N_EXPRESSION = EXPR_DIM  # FLAME/Motion-X expression dimensions used by the toolkit
JAW_JOINT = 22  # SMPL-X joint index of the jaw


def _rodrigues(aa: np.ndarray) -> np.ndarray:
    """``(N, 3)`` axis-angle -> ``(N, 3, 3)`` rotation matrices."""
    theta = np.linalg.norm(aa, axis=1, keepdims=True)
    axis = aa / np.maximum(theta, 1e-12)
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], 1).reshape(-1, 3, 3)
    s, c = np.sin(theta)[:, :, None], np.cos(theta)[:, :, None]
    return np.eye(3)[None] + s * k + (1 - c) * (k @ k)


@dataclass
class SmplxModel:
    """Arrays of an SMPL-X model file (see the module docstring for the schema)."""

    v_template: np.ndarray
    faces: np.ndarray
    j_regressor: np.ndarray
    parents: np.ndarray
    weights: np.ndarray
    shapedirs: np.ndarray  # (V, 3, S)
    exprdirs: np.ndarray  # (V, 3, E)
    posedirs: np.ndarray  # (9 * (J - 1), V * 3)
    path: Path | None = None

    def _sparse_weights(self) -> sp.csr_matrix:
        if getattr(self, "_w_csr", None) is None:
            self._w_csr = sp.csr_matrix(self.weights)
        return self._w_csr

    @property
    def n_vertices(self) -> int:
        return len(self.v_template)

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    @classmethod
    def load(cls, path: str | Path, num_shape: int | None = None) -> SmplxModel:
        """Read a model ``.npz``; ``num_shape`` shape directions precede the expression ones
        (default 300 when ``shapedirs`` has at least 350 columns, else half of them)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: SMPL-X model file not found")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: unreadable SMPL-X model file ({exc})") from None
        need = ("v_template", "f", "J_regressor", "kintree_table", "weights", "shapedirs", "posedirs")
        missing = [k for k in need if k not in data]
        if missing:
            raise ValueError(f"{path}: not an SMPL-X model file (missing {', '.join(missing)})")
        v = np.asarray(data["v_template"], dtype=np.float64)
        n_v = len(v)
        skel = load_model_skeleton(path)  # validates J_regressor and kintree_table
        n_j = skel.n_joints
        shapedirs = np.asarray(data["shapedirs"], dtype=np.float64)
        weights = np.asarray(data["weights"], dtype=np.float64)
        posedirs = np.asarray(data["posedirs"], dtype=np.float64)
        if shapedirs.ndim != 3 or shapedirs.shape[:2] != (n_v, 3):
            raise ValueError(f"{path}: shapedirs {shapedirs.shape} must be ({n_v}, 3, S)")
        if weights.shape != (n_v, n_j):
            raise ValueError(f"{path}: weights {weights.shape} must be ({n_v}, {n_j})")
        n_pose = 9 * (n_j - 1)
        if posedirs.shape == (n_v, 3, n_pose):
            posedirs = posedirs.reshape(n_v * 3, n_pose).T
        if posedirs.shape != (n_pose, n_v * 3):
            raise ValueError(f"{path}: posedirs {posedirs.shape} must be ({n_v}, 3, {n_pose})")
        s_total = shapedirs.shape[2]
        n_shape = num_shape if num_shape is not None else (300 if s_total >= 350 else s_total // 2)
        if not 0 <= n_shape < s_total:
            raise ValueError(f"{path}: shapedirs has {s_total} columns, no expression directions after {n_shape}")
        if n_j <= JAW_JOINT:
            raise ValueError(f"{path}: {n_j} joints, an SMPL-X model has 55 (jaw = joint {JAW_JOINT})")
        return cls(
            v_template=v,
            faces=np.asarray(data["f"], dtype=np.int32),
            j_regressor=_dense(data["J_regressor"]),
            parents=skel.parents,
            weights=weights,
            shapedirs=shapedirs[:, :, :n_shape],
            exprdirs=shapedirs[:, :, n_shape:],
            posedirs=posedirs,
            path=path,
        )

    def forward(
        self,
        root_orient: np.ndarray,
        body_pose: np.ndarray,
        trans: np.ndarray,
        expression: np.ndarray,
        jaw: np.ndarray,
        betas: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One frame of the posed mesh.

        Parameters
        ----------
        root_orient : ``(3,)``; body_pose : ``(21, 3)``; trans : ``(3,)``.
        expression : ``(E',)`` FLAME expression (the first ``min(E', E)`` directions are used).
        jaw : ``(3,)`` jaw axis-angle.
        betas : optional shape ``(S',)``.

        Returns
        -------
        vertices ``(V, 3)``, joints ``(J, 3)``, joint world rotations ``(J, 3, 3)``.
        """
        v = self.v_template.copy()
        if betas is not None:
            b = np.asarray(betas, dtype=np.float64)[: self.shapedirs.shape[2]]
            v += self.shapedirs[:, :, : len(b)] @ b
        e = np.asarray(expression, dtype=np.float64)[: self.exprdirs.shape[2]]
        v += self.exprdirs[:, :, : len(e)] @ e  # (V, 3)
        joints = self.j_regressor @ v  # (J, 3)
        pose = np.zeros((self.n_joints, 3))
        pose[0] = root_orient
        pose[1:22] = np.asarray(body_pose).reshape(21, 3)
        pose[JAW_JOINT] = jaw
        rot = _rodrigues(pose)  # (J, 3, 3)
        feat = (rot[1:] - np.eye(3)).reshape(-1)  # (9 (J-1),)
        v_posed = v + (feat @ self.posedirs).reshape(-1, 3)
        g = np.zeros((self.n_joints, 4, 4))
        g[:, 3, 3] = 1.0
        g[0, :3, :3], g[0, :3, 3] = rot[0], joints[0]
        for j in range(1, self.n_joints):
            p = self.parents[j]
            local = np.eye(4)
            local[:3, :3], local[:3, 3] = rot[j], joints[j] - joints[p]
            g[j] = g[p] @ local
        posed_joints = g[:, :3, 3].copy()
        a = g.copy()
        a[:, :3, 3] -= np.einsum("jab,jb->ja", g[:, :3, :3], joints)  # remove the rest joint
        t = (self._sparse_weights() @ a[:, :3, :].reshape(self.n_joints, 12)).reshape(-1, 3, 4)  # (V, 3, 4)
        verts = np.einsum("vab,vb->va", t[:, :, :3], v_posed) + t[:, :, 3]
        trans = np.asarray(trans, dtype=np.float64)
        return verts + trans, posed_joints + trans, g[:, :3, :3]


def _dense(a: object) -> np.ndarray:
    if hasattr(a, "toarray"):
        a = a.toarray()
    return np.asarray(a, dtype=np.float64)


class SmplxMotion:
    """A clip on the SMPL-X mesh: ``n_frames``, ``frame(i)`` like the procedural avatar.

    Joint positions and rotations for the cameras come from forward kinematics of the model's
    rest skeleton (the same joints LBS uses, at zero expression).
    """

    def __init__(self, model: SmplxModel, body: BodyMotion, flame: np.ndarray, color=(0.78, 0.66, 0.58)) -> None:
        flame = np.asarray(flame, dtype=np.float64)
        if flame.shape != (body.n_frames, FACE_DIM):
            raise ValueError(f"SMPL-X side: flame must be ({body.n_frames}, {FACE_DIM}), got {flame.shape}")
        self.model, self.body, self.flame = model, body, flame
        assert model.path is not None
        self.skeleton: Skeleton = load_model_skeleton(model.path)
        self.faces = model.faces
        self.colors = rgba(color, model.n_vertices)
        self._normals = NormalSolver(model.faces, model.n_vertices)
        fk = forward_kinematics(self.skeleton, body.root_orient, body.body_pose, body.trans, jaw_pose=jaw_of(flame))
        self.positions = fk.positions.double().numpy()
        self.rotations = fk.rotations.double().numpy()
        names = self.skeleton.names
        self._head = names.index("head")
        eyes = [i for i, n in enumerate(names) if n in ("left_eye_smplhf", "right_eye_smplhf")]
        rest = self.skeleton.rest_joints
        centre = rest[eyes].mean(axis=0) - (0.0, 0.0, 0.09) if len(eyes) == 2 else rest[self._head] + (0.0, 0.09, 0.0)
        self._head_offset = centre - rest[self._head]
        # the head for the close-up: vertices weighted over half to the head and its children (jaw, eyes)
        below = {self._head}
        for j in range(len(model.parents)):
            if int(model.parents[j]) in below:
                below.add(j)
        self.head_mask = np.asarray(model.weights[:, sorted(below)].sum(axis=1)).ravel() > 0.5

    @property
    def n_frames(self) -> int:
        return self.body.n_frames

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Vertices and normals ``(V, 3)`` float32 of frame ``i``."""
        b, f = self.body, self.flame[i]
        verts, _, _ = self.model.forward(b.root_orient[i], b.body_pose[i], b.trans[i], expression_of(f), jaw_of(f))
        v32 = verts.astype(np.float32)
        return v32, self._normals(v32)

    def head_center(self, i: int) -> np.ndarray:
        """World head centre ``(3,)`` at frame ``i``."""
        return self.positions[i, self._head] + self.rotations[i, self._head] @ self._head_offset
