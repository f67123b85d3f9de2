"""A pyrender mesh of fixed topology whose vertex buffers are updated in place every frame."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pyrender
from OpenGL import GL

from render.offscreen import OffscreenContext
from render.parts import MeshPart, single_part
from render.tangents import TangentFrames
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
    lights : the scene's light rig as shader uniforms (``Lighting.uniforms``, called per draw):
        parts with a normal map (and UVs) are then lit per pixel in the shader, their vertex
        colours carrying the unlit albedo (``None``: normal maps unused, every part lit per vertex).
    """

    def __init__(self, faces: np.ndarray, colors: np.ndarray, vertices: np.ndarray, normals: np.ndarray,
                 double_sided: bool = False, parts: list[MeshPart] | None = None,
                 textures: TextureCache | None = None, lights: Callable[[], dict] | None = None) -> None:
        self.parts = parts if parts is not None else single_part(len(vertices), faces, double_sided)
        self.albedo = np.asarray(colors, dtype=np.float32)
        self.primitives: list[pyrender.Primitive] = []
        self._interleaved: list[np.ndarray] = []
        self._tangents: list[TangentFrames | None] = []
        self._alpha = np.ones(len(vertices), np.float32)  # the shader's alpha code per vertex
        #: vertices lit per pixel (normal-mapped parts): their colours stay the albedo
        self.per_pixel = np.zeros(len(vertices), bool)
        textures = textures or TextureCache()
        for p in self.parts:
            sl = p.vertices
            uv = None
            if p.uv is not None and p.image is not None:
                uv = np.asarray(p.uv, np.float32).copy()
                uv[:, 1] = 1.0 - uv[:, 1]  # glTF's origin is top-left, GL's bottom-left
            mapped = lights is not None and uv is not None and p.normal_image is not None
            material = pyrender.MetallicRoughnessMaterial(
                baseColorFactor=(1.0, 1.0, 1.0, 1.0), doubleSided=p.double_sided,
                alphaMode="BLEND" if p.alpha_mode == "BLEND" else "OPAQUE",
                baseColorTexture=None if uv is None else textures.get(p.image),
                normalTexture=textures.get(p.normal_image, srgb=False) if mapped else None,
            )
            self._alpha[sl] = -float(p.alpha_cutoff) if p.alpha_mode == "MASK" else 1.0
            col = np.asarray(colors[sl], np.float32).copy()
            col[:, 3] = self._alpha[sl] * (col[:, 3] if p.alpha_mode == "BLEND" else 1.0)
            faces_local = (p.faces - sl.start).astype(np.int32)
            frames = tangents = None
            if mapped:
                material.b2f_lights, material.b2f_normal_scale = lights, float(p.normal_scale)
                frames = TangentFrames(uv, faces_local)
                tangents = frames.compute(vertices[sl], normals[sl])
                self.per_pixel[sl] = True
            prim = pyrender.Primitive(positions=vertices[sl], normals=normals[sl], tangents=tangents, texcoord_0=uv,
                                      color_0=col, indices=faces_local, material=material)
            self.primitives.append(prim)
            self._tangents.append(frames)
            width = 10 + (2 if uv is not None else 0) + (4 if mapped else 0)
            buf = np.empty((sl.stop - sl.start, width), dtype=np.float32)
            if uv is not None:
                buf[:, width - 6 : width - 4] = uv
            self._interleaved.append(buf)
        self.mesh = pyrender.Mesh(self.primitives)
        self.primitive = self.primitives[0]

    def alpha_coded(self, colors: np.ndarray) -> np.ndarray:
        """``colors (N, 4)`` with the shader's alpha code (MASK cutoffs) in the alpha channel."""
        out = colors.copy()
        out[:, 3] = np.where(self._alpha < 0, self._alpha, colors[:, 3])
        return out

    def tangents(self, vertices: np.ndarray, normals: np.ndarray) -> np.ndarray | None:
        """``(N, 4)`` tangents of the normal-mapped parts' vertices (zeros elsewhere) for these
        ``vertices`` and ``normals``, or ``None`` when no part is normal-mapped."""
        if not self.per_pixel.any():
            return None
        out = np.zeros((len(vertices), 4), np.float32)
        for p, frames in zip(self.parts, self._tangents, strict=True):
            if frames is not None:
                out[p.vertices] = frames.compute(vertices[p.vertices], normals[p.vertices])
        return out

    def update(self, gl: OffscreenContext, vertices: np.ndarray, normals: np.ndarray, colors: np.ndarray,
               tangents: np.ndarray | None = None) -> None:
        """Replace the vertices, normals (``(N, 3)``) and vertex colours (``(N, 4)``, linear light;
        the albedo is kept for the vertices lit per pixel); ``tangents``: :meth:`tangents` of the
        same vertices when the caller has them (computed here otherwise)."""
        colors = self.alpha_coded(colors)
        if self.per_pixel.any():
            colors[self.per_pixel, :3] = self.albedo[self.per_pixel, :3]
            if tangents is None:
                tangents = self.tangents(vertices, normals)
        for p, prim, buf, frames in zip(self.parts, self.primitives, self._interleaved, self._tangents, strict=True):
            sl = p.vertices
            part_tangents = None if frames is None else tangents[sl]
            if prim._vaid is None:  # not uploaded yet: pyrender uploads these on the first draw
                prim.positions = vertices[sl]
                prim.normals = normals[sl]
                prim.color_0 = colors[sl]
                if part_tangents is not None:
                    prim.tangents = part_tangents
                continue
            buf[:, 0:3] = vertices[sl]
            buf[:, 3:6] = normals[sl]
            if part_tangents is not None:
                buf[:, 6:10] = part_tangents
            buf[:, -4:] = colors[sl]
            gl.make_current()
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[0])
            GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, buf.nbytes, buf)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
