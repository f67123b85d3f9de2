"""A pyrender mesh of fixed topology whose vertex buffers are updated in place every frame."""

from __future__ import annotations

import numpy as np
import pyrender
from OpenGL import GL

from render.offscreen import OffscreenContext
from render.parts import MeshPart, single_part
from render.textures import TextureCache


class DynamicMesh:
    """A mesh of fixed topology whose vertices, normals and colours change per frame, one
    pyrender primitive per :class:`MeshPart` (each with its own vertex buffer).

    Parameters
    ----------
    faces : ``(M, 3)`` int32 (used when ``parts`` is ``None``: one opaque part).
    colors : ``(N, 4)`` float32 vertex colours.
    vertices, normals : initial ``(N, 3)`` arrays.
    parts : the materials (:class:`MeshPart`), covering the vertices in order.
    """

    def __init__(self, faces: np.ndarray, colors: np.ndarray, vertices: np.ndarray, normals: np.ndarray,
                 double_sided: bool = False, parts: list[MeshPart] | None = None,
                 textures: TextureCache | None = None) -> None:
        self.parts = parts if parts is not None else single_part(len(vertices), faces, double_sided)
        self.albedo = np.asarray(colors, dtype=np.float32)
        self.primitives: list[pyrender.Primitive] = []
        self._interleaved: list[np.ndarray] = []
        self._alpha = np.ones(len(vertices), np.float32)  # the shader's alpha code per vertex
        for p in self.parts:
            sl = p.vertices
            material = pyrender.MetallicRoughnessMaterial(
                baseColorFactor=(1.0, 1.0, 1.0, 1.0), doubleSided=p.double_sided,
                alphaMode="BLEND" if p.alpha_mode == "BLEND" else "OPAQUE",
                baseColorTexture=None if p.image is None or p.uv is None else (textures or TextureCache()).get(p.image),
            )
            uv = None
            if p.uv is not None and p.image is not None:
                uv = np.asarray(p.uv, np.float32).copy()
                uv[:, 1] = 1.0 - uv[:, 1]  # glTF's origin is top-left, GL's bottom-left
            self._alpha[sl] = -float(p.alpha_cutoff) if p.alpha_mode == "MASK" else 1.0
            col = np.asarray(colors[sl], np.float32).copy()
            col[:, 3] = self._alpha[sl] * (col[:, 3] if p.alpha_mode == "BLEND" else 1.0)
            faces_local = (p.faces - sl.start).astype(np.int32)
            prim = pyrender.Primitive(positions=vertices[sl], normals=normals[sl], texcoord_0=uv, color_0=col,
                                      indices=faces_local, material=material)
            self.primitives.append(prim)
            width = 10 + (2 if uv is not None else 0)
            buf = np.empty((sl.stop - sl.start, width), dtype=np.float32)
            if uv is not None:
                buf[:, 6:8] = uv
            self._interleaved.append(buf)
        self.mesh = pyrender.Mesh(self.primitives)
        self.primitive = self.primitives[0]

    def alpha_coded(self, colors: np.ndarray) -> np.ndarray:
        """``colors (N, 4)`` with the shader's alpha code (MASK cutoffs) in the alpha channel."""
        out = colors.copy()
        out[:, 3] = np.where(self._alpha < 0, self._alpha, colors[:, 3])
        return out

    def update(self, gl: OffscreenContext, vertices: np.ndarray, normals: np.ndarray, colors: np.ndarray) -> None:
        """Replace the vertices, normals (``(N, 3)``) and vertex colours (``(N, 4)``, linear light)."""
        colors = self.alpha_coded(colors)
        for p, prim, buf in zip(self.parts, self.primitives, self._interleaved, strict=True):
            sl = p.vertices
            if prim._vaid is None:  # not uploaded yet: pyrender uploads these on the first draw
                prim.positions = vertices[sl]
                prim.normals = normals[sl]
                prim.color_0 = colors[sl]
                continue
            buf[:, 0:3] = vertices[sl]
            buf[:, 3:6] = normals[sl]
            buf[:, -4:] = colors[sl]
            gl.make_current()
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[0])
            GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, buf.nbytes, buf)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
