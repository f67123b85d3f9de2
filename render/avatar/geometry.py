"""Small mesh builders for the procedural avatar (numpy only, fixed topology).

Every builder returns a :class:`Part`: vertices, faces and per-vertex RGBA colours. Dynamic
parts (lids, lips, brows) are rebuilt every frame with the same topology, so only the vertex
array changes; :class:`NormalSolver` turns any vertex array of a fixed topology into smooth
vertex normals with one sparse product.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass
class Part:
    """A triangle mesh piece.

    Attributes
    ----------
    vertices : ``(N, 3)`` float32.
    faces : ``(M, 3)`` int32, indices into ``vertices``.
    colors : ``(N, 4)`` float32 RGBA in [0, 1].
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)


def merge(parts: list[Part]) -> tuple[Part, list[slice]]:
    """Concatenate parts into one mesh; also return each part's vertex slice."""
    verts, faces, cols, slices = [], [], [], []
    offset = 0
    for p in parts:
        verts.append(p.vertices)
        faces.append(p.faces + offset)
        cols.append(p.colors)
        slices.append(slice(offset, offset + p.n_vertices))
        offset += p.n_vertices
    merged = Part(
        np.concatenate(verts).astype(np.float32),
        np.concatenate(faces).astype(np.int32),
        np.concatenate(cols).astype(np.float32),
    )
    return merged, slices


def rgba(color: tuple[float, float, float], n: int) -> np.ndarray:
    """``(n, 4)`` copies of an opaque colour."""
    out = np.ones((n, 4), dtype=np.float32)
    out[:, :3] = color
    return out


def grid_faces(rows: int, cols: int, wrap: bool = False) -> np.ndarray:
    """Triangles of a ``rows x cols`` vertex grid (row-major); ``wrap`` joins the last column
    to the first."""
    c_max = cols if wrap else cols - 1
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(c_max), indexing="ij")
    r, c = r.ravel(), c.ravel()
    c1 = (c + 1) % cols
    a, b, d, e = r * cols + c, r * cols + c1, (r + 1) * cols + c, (r + 1) * cols + c1
    return np.concatenate([np.stack([a, d, b], 1), np.stack([b, d, e], 1)]).astype(np.int32)


def ellipsoid(
    center, radii, color, n_lat: int = 12, n_lon: int = 16, rotation: np.ndarray | None = None
) -> Part:
    """A UV ellipsoid (poles on +/-y) with ``radii`` along its own x, y, z axes."""
    theta = np.linspace(0.0, np.pi, n_lat + 1)  # polar angle from +y
    phi = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], -1).reshape(-1, 3)
    v = unit * np.asarray(radii, dtype=np.float64)
    if rotation is not None:
        v = v @ np.asarray(rotation).T
    v = v + np.asarray(center, dtype=np.float64)
    return Part(v.astype(np.float32), grid_faces(n_lat + 1, n_lon, wrap=True), rgba(color, len(v)))


def _frame_for(direction: np.ndarray) -> np.ndarray:
    """``(3, 3)`` rotation whose third column is ``direction`` (unit)."""
    z = direction / max(np.linalg.norm(direction), 1e-9)
    ref = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], 1)


def limb(
    a, b, r_a: float, r_b: float, color, n_ring: int = 12, n_seg: int = 6, n_cap: int = 4,
    depth: float = 1.0, cap_b: float = 1.0,
) -> Part:
    """A tapered capsule from point ``a`` (radius ``r_a``) to ``b`` (radius ``r_b``).

    ``depth`` scales the cross-section along world z for a vertical limb (a flatter torso);
    ``cap_b`` scales the length of the end cap at ``b``.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    frame = _frame_for(axis)
    # profile (t along axis in metres, radius): cap at a, body, cap at b
    prof = []
    for k in range(n_cap, 0, -1):
        ang = k / n_cap * np.pi / 2
        prof.append((-r_a * np.sin(ang), r_a * np.cos(ang)))
    for k in range(n_seg + 1):
        u = k / n_seg
        prof.append((u * length, r_a + (r_b - r_a) * u))
    for k in range(1, n_cap + 1):
        ang = k / n_cap * np.pi / 2
        prof.append((length + cap_b * r_b * np.sin(ang), r_b * np.cos(ang)))
    prof_a = np.array(prof)
    phi = np.linspace(0.0, 2 * np.pi, n_ring, endpoint=False)
    ring = np.stack([np.cos(phi), np.sin(phi)], 1)  # (R, 2)
    local = np.zeros((len(prof_a), n_ring, 3))
    local[..., 0] = prof_a[:, 1:2] * ring[None, :, 0] * depth
    local[..., 1] = prof_a[:, 1:2] * ring[None, :, 1]
    local[..., 2] = prof_a[:, 0:1]
    v = local.reshape(-1, 3) @ frame.T + a
    faces = grid_faces(len(prof_a), n_ring, wrap=True)[:, ::-1].copy()  # outward winding
    return Part(v.astype(np.float32), faces, rgba(color, len(v)))


def tube_faces(n_points: int, n_ring: int) -> np.ndarray:
    """Faces of :func:`tube_vertices` output (``n_points`` rings of ``n_ring``)."""
    return grid_faces(n_points, n_ring, wrap=True)[:, ::-1].copy()  # outward winding


def tube_vertices(points: np.ndarray, r_up: np.ndarray, r_out: np.ndarray, n_ring: int = 6) -> np.ndarray:
    """Vertices of an elliptic tube along a curve lying roughly in the x-y plane (facing +z).

    Parameters
    ----------
    points : ``(N, 3)`` centre line.
    r_up, r_out : ``(N,)`` half-thickness in the curve's in-plane normal and along +z.
    n_ring : vertices per cross-section.

    Returns
    -------
    ``(N * n_ring, 3)`` float64 vertices, ring-major (matching :func:`tube_faces`).
    """
    d = np.empty_like(points)
    d[1:-1] = points[2:] - points[:-2]
    d[0], d[-1] = points[1] - points[0], points[-1] - points[-2]
    # in-plane normal: +z x tangent (the tangent's x-y part turned by 90 degrees)
    norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    ux, uy = -d[:, 1] / norm, d[:, 0] / norm
    cu, co = _ring(n_ring)
    ru = r_up[:, None] * cu[None, :]  # (N, R)
    v = np.empty((len(points), n_ring, 3))
    v[..., 0] = points[:, 0:1] + ru * ux[:, None]
    v[..., 1] = points[:, 1:2] + ru * uy[:, None]
    v[..., 2] = points[:, 2:3] + r_out[:, None] * co[None, :]
    return v.reshape(-1, 3)


@functools.lru_cache(maxsize=8)
def _ring(n_ring: int) -> tuple[np.ndarray, np.ndarray]:
    phi = np.linspace(0.0, 2 * np.pi, n_ring, endpoint=False)
    return np.cos(phi), np.sin(phi)


class NormalSolver:
    """Smooth vertex normals for a fixed topology: area-weighted face normals summed per vertex
    through one precomputed sparse incidence matrix."""

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        self.faces = np.asarray(faces, dtype=np.int64)
        m = len(self.faces)
        rows = self.faces.ravel()
        cols = np.repeat(np.arange(m), 3)
        self._incidence = sp.csr_matrix(
            (np.ones(3 * m, dtype=np.float32), (rows, cols)), shape=(n_vertices, m)
        )

    def __call__(self, vertices: np.ndarray) -> np.ndarray:
        """``(N, 3)`` vertices -> ``(N, 3)`` unit normals (float32)."""
        f = self.faces
        v0, v1, v2 = vertices[f[:, 0]], vertices[f[:, 1]], vertices[f[:, 2]]
        fn = np.cross(v1 - v0, v2 - v0)  # (M, 3), length = 2 * area
        n = self._incidence @ fn
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        n = n / np.maximum(norm, 1e-20)
        n[norm[:, 0] < 1e-20] = (0.0, 0.0, 1.0)
        return n.astype(np.float32)
