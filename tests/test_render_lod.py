"""The full-body view's fewer triangles (render.lod): vertex merges of the original mesh that keep
its seams and orientation, drawn in the body view only (real OSMesa renders of a character)."""

from __future__ import annotations

import numpy as np
import pytest

from render.config import RenderConfig
from render.lod import MIN_TRIANGLES, reduce_faces
from render.motion import BodyMotion, SideSpec


def _sphere_with_a_seam(n_lat: int = 24, n_lon: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere whose meridian seam has its vertices twice (as a glTF export splits them)."""
    theta = np.linspace(0.05, np.pi - 0.05, n_lat)
    phi = np.linspace(0.0, 2 * np.pi, n_lon + 1)  # the last column repeats the first: the seam
    t, p = np.meshgrid(theta, phi, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    w = n_lon + 1
    faces = []
    for i in range(n_lat - 1):
        for j in range(n_lon):
            a, b, c, d = i * w + j, i * w + j + 1, (i + 1) * w + j, (i + 1) * w + j + 1
            faces += [(a, b, c), (b, d, c)]
    return v, np.array(faces, np.int32)


def _border_edges(faces: np.ndarray) -> set[tuple[int, int]]:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    return {tuple(x) for x in uniq[count == 1]}


def _orientation(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each triangle's normal against the outward direction (the sphere's centroid of the triangle)."""
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    return np.sum(np.cross(b - a, c - a) * (a + b + c), axis=1)


def test_reduced_faces_are_the_original_vertices_with_seams_and_orientation_kept() -> None:
    v, faces = _sphere_with_a_seam()
    outward = np.sign(_orientation(v, faces)[0])
    reduced = reduce_faces(v, faces, 0.5)
    assert abs(len(reduced) - 0.5 * len(faces)) <= 0.05 * len(faces)
    assert set(np.unique(reduced)) <= set(np.unique(faces))  # original vertex indices only
    # the seam and the open poles stay as they were: no crack where a glTF export splits vertices
    assert _border_edges(reduced) == _border_edges(faces)
    assert np.all(np.sign(_orientation(v, reduced)) == outward)  # no triangle turned over
    assert len(np.unique(np.sort(reduced, axis=1), axis=0)) == len(reduced)  # no doubled triangle


def test_small_parts_and_keep_one_are_drawn_whole() -> None:
    v, faces = _sphere_with_a_seam(6, 8)
    assert len(faces) < MIN_TRIANGLES
    assert reduce_faces(v, faces, 0.5) is faces
    v, faces = _sphere_with_a_seam()
    assert reduce_faces(v, faces, 1.0) is faces


def test_the_share_grows_above_512_px_sides_only() -> None:
    assert RenderConfig.for_size(344, 344).body_view_keep == 0.5
    assert RenderConfig.for_size(512, 512).body_view_keep == 0.5
    assert RenderConfig.for_size(1024, 1024).body_view_keep == 1.0
    assert RenderConfig.for_size(512, 512, body_triangles=1.0).body_view_keep == 1.0
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="body_triangles"):
            RenderConfig(body_triangles=bad)


@pytest.mark.requires_gl
def test_the_body_view_draws_fewer_triangles_and_looks_the_same_and_the_close_up_is_untouched(gl_ok, tmp_path) -> None:
    pytest.importorskip("pyrender")
    from render.avatar.expressions import expression_weights
    from render.character.synthetic import HumanoidSpec, write_humanoid
    from render.stimulus import PairRenderer, _Cache, render_pair_frames

    glb = write_humanoid(tmp_path / "c.glb", HumanoidSpec(detail=1.0))
    n = 4
    pose = np.zeros((n, 21, 3))
    pose[:, 15, 2] = -1.2  # the left arm raised
    body = BodyMotion(np.zeros((n, 3)), pose, np.tile([0.0, 0.93, 0.0], (n, 1)))
    face = np.tile(expression_weights("happy"), (n, 1)).astype(np.float32)
    left, right = SideSpec(body, face), SideSpec(body, np.zeros_like(face))
    frames = {}
    for keep in (1.0, 0.5):
        config = RenderConfig.for_size(256, 256, character=glb, body_triangles=keep)
        frames[keep] = render_pair_frames(left, right, config).astype(int)
        motion = PairRenderer(left, right, config, _Cache()).motions[0]
        drawn = sum(len(p.faces) for p in motion.body_parts)
        total = sum(len(p.faces) for p in motion.parts)
        assert drawn == total if keep == 1.0 else drawn <= 0.6 * total
    config = RenderConfig.for_size(256, 256, character=glb)
    x0, y0, x1, y1 = config.inset_box()
    closeups = [np.s_[:, y0:y1, k * config.width + x0:k * config.width + x1] for k in (0, 1)]
    for c in closeups:  # the face close-ups keep every triangle: the same pixels
        assert np.array_equal(frames[1.0][c], frames[0.5][c])
    diff = np.abs(frames[1.0] - frames[0.5])
    for c in closeups:
        diff[c] = 0
    assert diff.max() > 0  # the body view did change ...
    assert diff.mean() < 0.5  # ... along a few silhouette pixels only
    assert (diff.max(-1) > 40).mean() < 0.01
