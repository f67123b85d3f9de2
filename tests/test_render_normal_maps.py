"""Normal maps (glTF ``normalTexture``) through real OSMesa: tangent frames, the per-pixel light
against the CPU's per-vertex light of the same normals, and the loader on a real export."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from render.config import RenderConfig
from render.lighting import Lighting
from render.tangents import TangentFrames
from tests.character_support import RPM

pyrender = pytest.importorskip("pyrender")

# a quad facing the camera (+z); glTF UVs, origin top-left: u along +x, v down the screen
V = np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]], np.float32)
UV = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
FACES = np.array([[0, 2, 1], [0, 3, 2]], np.int32)
WHITE = np.full((8, 8, 4), 255, np.uint8)
ALBEDO = np.tile([0.45, 0.4, 0.35, 1.0], (4, 1)).astype(np.float32)


def test_tangent_frames_follow_u_with_the_bitangent_along_v():
    gl_uv = UV.copy()
    gl_uv[:, 1] = 1.0 - gl_uv[:, 1]  # as DynamicMesh uploads them
    n = np.tile([0, 0, 1.0], (4, 1))
    t = TangentFrames(gl_uv, FACES).compute(V, n)
    np.testing.assert_allclose(t, np.tile([1.0, 0, 0, 1.0], (4, 1)), atol=1e-6)
    mirrored = TangentFrames(gl_uv * [-1, 1], FACES).compute(V, n)  # u mirrored: the other hand
    np.testing.assert_allclose(mirrored, np.tile([-1.0, 0, 0, -1.0], (4, 1)), atol=1e-6)
    bent = TangentFrames(gl_uv, FACES).compute(V, np.tile([0.6, 0, 0.8], (4, 1)))
    np.testing.assert_allclose(bent[:, :3] @ [0.6, 0, 0.8], 0.0, atol=1e-6)  # orthogonal to the normal


def _render(gl, normals: np.ndarray, normal_image: np.ndarray | None) -> np.ndarray:
    from render.parts import MeshPart
    from render.scene import DynamicMesh, look_at

    lighting = Lighting(RenderConfig(), np.array([0.0, 1.0]))  # lit from the camera's side (+z)
    part = MeshPart(slice(0, 4), FACES, uv=UV, image=WHITE, normal_image=normal_image)
    mesh = DynamicMesh(FACES, ALBEDO, V, normals, parts=[part], lights=lighting.uniforms)
    mesh.update(gl, V, normals, lighting.shade(ALBEDO, normals))
    scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 1.0))
    scene.add(mesh.mesh)
    scene.add(pyrender.PerspectiveCamera(yfov=np.radians(60), aspectRatio=1.0), pose=look_at([0, 0, 1.6], [0, 0, 0]))
    return gl.render(scene, 32, 32, samples=1)[16, 16, :3].astype(int)


def _encoded(n: np.ndarray) -> np.ndarray:
    return np.tile(np.round((np.append(n, 1.0) + 1.0) * 127.5).clip(0, 255).astype(np.uint8), (8, 8, 1))


@pytest.mark.requires_gl
def test_a_normal_map_lights_each_pixel_as_the_cpu_lights_that_normal(gl_ok):
    from render.scene import OffscreenContext

    a = np.radians(60)
    flat = np.tile([0, 0, 1.0], (4, 1)).astype(np.float32)
    with OffscreenContext(32, 32) as gl:
        plain = _render(gl, flat, None)
        assert np.abs(_render(gl, flat, _encoded(np.array([0, 0, 1.0]))) - plain).max() <= 2  # a flat map: no change
        for tilt in (np.array([np.sin(a), 0, np.cos(a)]), np.array([0, np.sin(a), np.cos(a)]),
                     np.array([-np.sin(a), 0, np.cos(a)]), np.array([0, -np.sin(a), np.cos(a)])):
            mapped = _render(gl, flat, _encoded(tilt))
            # the same normal as vertex normals, lit on the CPU: map +X is u (right), +Y is up
            cpu = _render(gl, np.tile(tilt, (4, 1)).astype(np.float32), None)
            assert np.abs(mapped - cpu).max() <= 3, (tilt, mapped, cpu)
            assert np.abs(mapped - plain).max() >= 6, (tilt, mapped, plain)  # and it moved the light


@pytest.mark.skipif(not RPM.is_file(), reason=f"the real export is not here ({RPM}: shared/characters absent)")
@pytest.mark.requires_gl
def test_the_real_exports_normal_maps_are_read_and_drawn(gl_ok):
    from render.conditions import condition_side
    from render.motion import demo_body
    from render.stimulus import render_pair_frames, side_motion

    cfg = RenderConfig.for_size(128, 128, character=RPM)
    body = demo_body(2)
    mapped = {p.name for p in side_motion(condition_side("static", body), cfg).parts if p.normal_image is not None}
    assert mapped == {"Wolf3D_Body", "Wolf3D_Outfit_Bottom", "Wolf3D_Outfit_Footwear", "Wolf3D_Outfit_Top", "Wolf3D_Hair"}
    side = condition_side("static", body)
    on = render_pair_frames(side, side, cfg)[0].astype(int)
    off = render_pair_frames(side, side, dataclasses.replace(cfg, normal_maps=False))[0].astype(int)
    changed = np.abs(on - off).sum(-1) > 6
    assert 0.002 < changed.mean() < 0.2  # the clothes and hair, not the whole frame
