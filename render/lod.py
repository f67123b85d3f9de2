"""Fewer triangles for the full-body view of a detailed character.

llvmpipe's multisampled rasteriser pays per triangle, and a character's figure in the body view
is about 400 px tall: 15k triangles there are about 2 pixels each. The body view draws a
reduced set of each part's triangles; the face close-up draws them all.

The reduction is fast_simplification's quadric edge collapses (open borders, hence UV seams
and part edges, kept), applied as **vertex merges**: each collapsed vertex takes a surviving
vertex of the same part, so the reduced triangles index the original vertices, and skinning,
morph targets (the face's expressions), UVs, colours and tangents are those of the full mesh.
"""

from __future__ import annotations

import dataclasses

import fast_simplification
import numpy as np

from render.parts import MeshPart

#: parts with fewer triangles are drawn whole
MIN_TRIANGLES = 200


def reduce_faces(vertices: np.ndarray, faces: np.ndarray, keep: float) -> np.ndarray:
    """About ``keep`` of ``faces (F, 3)`` (indices into ``vertices (V, 3)``), as triangles of the
    same vertex indices: the survivors of the collapses stand where they stood."""
    faces = np.asarray(faces)
    if keep >= 1.0 or len(faces) < MIN_TRIANGLES:
        return faces
    used = np.unique(faces)
    local = np.searchsorted(used, faces).astype(np.int32)
    _, _, collapses = fast_simplification.simplify(
        np.asarray(vertices, np.float64)[used], local, target_count=max(1, int(round(keep * len(faces)))),
        return_collapses=True, preserve_border=True)
    survivor = np.arange(len(used))
    for kept, gone in collapses[::-1]:  # last first: a kept vertex's own later collapse is known
        survivor[gone] = survivor[kept]
    merged = survivor[local]
    proper = (merged[:, 0] != merged[:, 1]) & (merged[:, 1] != merged[:, 2]) & (merged[:, 0] != merged[:, 2])
    merged = merged[proper]
    _, first = np.unique(np.sort(merged, axis=1), axis=0, return_index=True)  # one of each doubled triangle
    return used[merged[np.sort(first)]].astype(faces.dtype)


def reduced_parts(parts: list[MeshPart], vertices: np.ndarray, keep: float) -> list[MeshPart]:
    """``parts`` with about ``keep`` of each part's triangles (:func:`reduce_faces` on ``vertices``,
    a rest pose); textures and the other fields are the same objects."""
    if keep >= 1.0:
        return list(parts)
    return [dataclasses.replace(p, faces=reduce_faces(vertices, p.faces, keep)) for p in parts]
