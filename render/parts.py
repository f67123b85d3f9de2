"""Material parts of a mesh (pyrender-free, so loaders can build them without a GL platform)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MeshPart:
    """One material of a mesh: a range of its vertices and their triangles.

    Attributes
    ----------
    vertices : the part's vertex slice of the whole mesh.
    faces : ``(F, 3)`` triangles, indices into the whole mesh.
    uv : ``(n, 2)`` glTF texture coordinates of the part's vertices (origin top-left), or ``None``.
    image : ``(H, W, 3|4)`` uint8 base-colour texture (sRGB), or ``None``.
    alpha_mode : glTF ``OPAQUE`` / ``MASK`` / ``BLEND``; ``alpha_cutoff`` for MASK.
    double_sided : no back-face culling.
    name : the material's name.
    normal_image : ``(H, W, 3|4)`` uint8 tangent-space normal map (glTF ``normalTexture``, linear
        data, read through ``uv``), or ``None``; ``normal_scale`` its ``scale``.
    """

    vertices: slice
    faces: np.ndarray
    uv: np.ndarray | None = None
    image: np.ndarray | None = None
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    name: str = ""
    normal_image: np.ndarray | None = None
    normal_scale: float = 1.0


def single_part(n_vertices: int, faces: np.ndarray, double_sided: bool = False) -> list[MeshPart]:
    """The whole mesh as one untextured opaque part."""
    return [MeshPart(slice(0, n_vertices), np.asarray(faces, np.int32), double_sided=double_sided)]


def subset_parts(parts: list[MeshPart], keep: np.ndarray) -> tuple[list[MeshPart], np.ndarray]:
    """The parts restricted to the triangles whose three vertices are all in ``keep`` (``(V,)``
    bool), re-indexed onto the kept vertices; returns ``(parts, kept vertex indices)``."""
    keep = np.asarray(keep, bool)
    index = np.flatnonzero(keep)
    new_of = np.full(len(keep), -1, np.int64)
    new_of[index] = np.arange(len(index))
    out = []
    for p in parts:
        own = index[(index >= p.vertices.start) & (index < p.vertices.stop)]
        tri = p.faces[np.all(keep[p.faces], axis=1)] if len(p.faces) else p.faces
        if not len(own) or not len(tri):
            continue
        sl = slice(int(new_of[own[0]]), int(new_of[own[-1]]) + 1)
        uv = None if p.uv is None else p.uv[own - p.vertices.start]
        out.append(MeshPart(sl, new_of[tri].astype(np.int32), uv, p.image, p.alpha_mode, p.alpha_cutoff,
                            p.double_sided, p.name, p.normal_image, p.normal_scale))
    return out, index
