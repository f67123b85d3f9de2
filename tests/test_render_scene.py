"""Real OSMesa rendering: a primitive's coverage, the shader-cache fix, the stage backdrop."""

from __future__ import annotations

import numpy as np
import pytest

pyrender = pytest.importorskip("pyrender")


@pytest.fixture(scope="module")
def gl(gl_ok):
    from render.scene import OffscreenContext

    with OffscreenContext(128, 96) as ctx:
        yield ctx


def _sphere_scene(radius: float, distance: float, yfov: float):
    import trimesh

    from render.scene import look_at

    scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0))
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    scene.add(pyrender.Mesh.from_trimesh(mesh))
    scene.add(pyrender.PerspectiveCamera(yfov=yfov, aspectRatio=128 / 96), pose=look_at([0, 0, distance], [0, 0, 0]))
    return scene


@pytest.mark.requires_gl
def test_sphere_covers_its_projected_disc(gl):
    r, d, yfov = 0.5, 3.0, np.radians(40)
    rgba = gl.render(_sphere_scene(r, d, yfov))
    assert rgba.shape == (96, 128, 4) and rgba.dtype == np.uint8
    frac = float((rgba[..., 3] > 0).mean())
    # by hand: the sphere's silhouette is a disc of angular radius asin(r / d); on the image
    # its radius is f * tan(asin(r / d)) with f = (H / 2) / tan(yfov / 2)
    f = 48 / np.tan(yfov / 2)
    px = f * np.tan(np.arcsin(r / d))
    expected = np.pi * px**2 / (128 * 96)
    assert frac == pytest.approx(expected, rel=0.05)
    # the silhouette is centred
    ys, xs = np.nonzero(rgba[..., 3])
    assert xs.mean() == pytest.approx(63.5, abs=1.0) and ys.mean() == pytest.approx(47.5, abs=1.0)


@pytest.mark.requires_gl
def test_smaller_viewport_and_stable_shader_cache(gl):
    scene = _sphere_scene(0.5, 3.0, np.radians(40))
    gl.render(scene)
    cache = gl._offscreen._renderer._program_cache
    n_programs = len(cache._program_cache)
    small = gl.render(scene, 64, 48)
    assert small.shape == (48, 64, 4)
    for _ in range(3):
        gl.render(scene)
    # without the fix pyrender compiled a new program for every draw under OSMesa
    assert len(cache._program_cache) == n_programs
    with pytest.raises(ValueError, match="exceeds"):
        gl.render(scene, 256, 256)


@pytest.mark.requires_gl
def test_dynamic_mesh_update_moves_the_pixels(gl):
    from render.scene import DynamicMesh, look_at

    v = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0, 0.5, 0]], dtype=np.float32)
    n = np.tile([0, 0, 1.0], (3, 1)).astype(np.float32)
    col = np.ones((3, 4), dtype=np.float32)
    mesh = DynamicMesh(np.array([[0, 1, 2]], dtype=np.int32), col, v, n)
    scene = pyrender.Scene(bg_color=(0, 0, 0, 0))
    scene.add(mesh.mesh)
    scene.add(pyrender.PerspectiveCamera(yfov=np.radians(40), aspectRatio=128 / 96), pose=look_at([0, 0, 3], [0, 0, 0]))
    before = gl.render(scene)[..., 3] > 0
    mesh.update(gl, v + np.array([0.6, 0, 0], np.float32), n, col * np.array([1, 0, 0, 1], np.float32))
    after = gl.render(scene)
    xs_before = np.nonzero(before)[1].mean()
    xs_after = np.nonzero(after[..., 3])[1].mean()
    assert xs_after > xs_before + 10  # moved right on screen
    drawn = after[after[..., 3] > 0]
    assert np.all(drawn[:, 0] == 255) and np.all(drawn[:, 1] == 0)  # new vertex colour (red)
