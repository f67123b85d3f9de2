"""Per-vertex tangent frames for normal mapping, from a mesh's positions, normals and UVs."""

from __future__ import annotations

import numpy as np
from scipy import sparse


class TangentFrames:
    """Tangents ``(N, 4)`` (xyz and the bitangent's handedness ``w``, glTF's convention) of a mesh
    of fixed topology and UVs, recomputed from each frame's positions and normals.

    ``uv (N, 2)`` are GL texture coordinates (origin bottom-left, the way the textures are
    uploaded), so the bitangent points along increasing ``v``: the normal map's ``+Y``.
    ``faces (F, 3)`` index the ``N`` vertices. Each triangle's UV gradients are fixed and its
    tangent and bitangent are summed into its three vertices (a sparse product per frame).
    """

    def __init__(self, uv: np.ndarray, faces: np.ndarray) -> None:
        uv = np.asarray(uv, np.float32)
        self.faces = np.asarray(faces, np.int64)
        d1 = uv[self.faces[:, 1]] - uv[self.faces[:, 0]]
        d2 = uv[self.faces[:, 2]] - uv[self.faces[:, 0]]
        det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=np.abs(det) > 1e-12)
        self._d1, self._d2, self._inv = d1, d2, inv
        n, f = len(uv), len(self.faces)
        rows = self.faces.reshape(-1)
        cols = np.repeat(np.arange(f), 3)
        self._sum = sparse.csr_matrix((np.ones(3 * f, np.float32), (rows, cols)), shape=(n, f))

    def compute(self, positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """``(N, 4)`` float32 unit tangents orthogonal to the unit ``normals``, with handedness."""
        p = np.asarray(positions, np.float32)
        e1 = p[self.faces[:, 1]] - p[self.faces[:, 0]]
        e2 = p[self.faces[:, 2]] - p[self.faces[:, 0]]
        inv = self._inv[:, None]
        t = (e1 * self._d2[:, 1:2] - e2 * self._d1[:, 1:2]) * inv
        b = (e2 * self._d1[:, 0:1] - e1 * self._d2[:, 0:1]) * inv
        t, b = self._sum @ t, self._sum @ b
        n = np.asarray(normals, np.float32)
        t -= n * np.sum(n * t, axis=1, keepdims=True)  # Gram-Schmidt against the normal
        length = np.linalg.norm(t, axis=1, keepdims=True)
        bad = length[:, 0] <= 1e-9  # no UV gradient here: any unit vector orthogonal to the normal
        t = t / np.maximum(length, 1e-12)
        if bad.any():
            nb = n[bad]
            fallback = np.cross(nb, np.where(np.abs(nb[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
            t[bad] = fallback / np.linalg.norm(fallback, axis=1, keepdims=True)
        w = np.where(np.sum(np.cross(n, t) * b, axis=1) < 0.0, -1.0, 1.0)
        return np.concatenate([t, w[:, None]], axis=1).astype(np.float32)
