"""pyrender scenes built once per side: one dynamic avatar mesh, a floor, lights, two cameras.

Per frame only the avatar's vertex buffer (uploaded in place with ``glBufferSubData``) and the
node poses change. :class:`OffscreenContext` wraps ``pyrender.OffscreenRenderer`` in a context
manager that calls ``delete()``.

Two pyrender 0.1.45 quirks are handled here (both pinned by the install):

* under OSMesa, PyOpenGL returns a new context handle object on every call, so pyrender's
  shader cache (keyed by that handle) missed on every draw and recompiled the shaders (~0.5 s a
  frame); :class:`_StableProgramCache` keys programs by shader names and defines only (one
  context per renderer).
* ``OffscreenRenderer.render`` recreates an OSMesa context whenever the size changes and always
  reads back (and linearises) depth; :meth:`OffscreenContext.render` renders a smaller viewport
  into the same buffer and reads colour only.
"""

from __future__ import annotations

import logging

import numpy as np
import pyrender
from OpenGL import GL
from pyrender.shader_program import ShaderProgramCache

from render.config import RenderConfig

logger = logging.getLogger(__name__)


class _StableProgramCache(ShaderProgramCache):
    """pyrender's shader cache keyed without the (unstable under OSMesa) context handle."""

    def __init__(self, shader_dir=None) -> None:
        super().__init__(shader_dir)
        self._stable: dict[tuple, object] = {}

    def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted((defines or {}).items())))
        program = self._stable.get(key)
        if program is None:
            program = super().get_program(vertex_shader, fragment_shader, geometry_shader, defines)
            self._stable[key] = program
        return program

    def clear(self) -> None:
        super().clear()
        self._stable = {}


class OffscreenContext:
    """One GL context for all rendering of a process; ``with OffscreenContext(w, h) as gl:``.

    ``width x height`` is the largest image it renders; :meth:`render` takes any smaller size.
    """

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = width, height
        self._offscreen: pyrender.OffscreenRenderer | None = None

    def __enter__(self) -> OffscreenContext:
        self._offscreen = pyrender.OffscreenRenderer(self.width, self.height)
        self._offscreen._renderer._program_cache = _StableProgramCache()
        return self

    def __exit__(self, *exc) -> None:
        if self._offscreen is not None:
            self._offscreen.delete()
            self._offscreen = None

    def _require(self) -> pyrender.OffscreenRenderer:
        if self._offscreen is None:
            raise RuntimeError("OffscreenContext used outside its 'with' block")
        return self._offscreen

    def make_current(self) -> None:
        self._require()._platform.make_current()

    def render(self, scene: pyrender.Scene, width: int | None = None, height: int | None = None) -> np.ndarray:
        """Render ``scene`` from its main camera: ``(height, width, 3)`` uint8 RGB."""
        off = self._require()
        width = self.width if width is None else width
        height = self.height if height is None else height
        if width > self.width or height > self.height:
            raise ValueError(f"render size {width}x{height} exceeds the context's {self.width}x{self.height}")
        off._platform.make_current()
        inner = off._renderer
        inner.viewport_width, inner.viewport_height = width, height
        if off._platform.supports_framebuffers():  # EGL: pyrender's own offscreen framebuffer
            color, _ = inner.render(scene, pyrender.RenderFlags.OFFSCREEN)
            return color
        inner.render(scene, pyrender.RenderFlags.NONE)
        return inner.read_color_buf()


class DynamicMesh:
    """A single-primitive mesh of fixed topology whose vertices and normals change per frame.

    Parameters
    ----------
    faces : ``(M, 3)`` int32.
    colors : ``(N, 4)`` float32 vertex colours.
    vertices, normals : initial ``(N, 3)`` arrays.
    """

    def __init__(self, faces: np.ndarray, colors: np.ndarray, vertices: np.ndarray, normals: np.ndarray) -> None:
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=(1.0, 1.0, 1.0, 1.0), metallicFactor=0.0, roughnessFactor=0.75
        )
        self.primitive = pyrender.Primitive(
            positions=vertices, normals=normals, color_0=colors, indices=faces, material=material
        )
        self.mesh = pyrender.Mesh([self.primitive])
        # interleaved [position 3, normal 3, colour 4] exactly as pyrender lays out its buffer
        self._interleaved = np.empty((len(vertices), 10), dtype=np.float32)
        self._interleaved[:, 6:] = self.primitive.color_0

    def update(self, gl: OffscreenContext, vertices: np.ndarray, normals: np.ndarray) -> None:
        """Replace the vertices and normals (``(N, 3)``)."""
        prim = self.primitive
        if prim._vaid is None:  # not uploaded yet: pyrender uploads these on the first draw
            prim.positions = vertices
            prim.normals = normals
            return
        buf = self._interleaved
        buf[:, 0:3] = vertices
        buf[:, 3:6] = normals
        gl.make_current()
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[0])
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, buf.nbytes, buf)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """``(4, 4)`` camera pose (OpenGL convention: the camera looks down its -z)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(np.asarray(up, float), back)
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, true_up, back, eye
    return pose


class SideScene:
    """The scene of one side: avatar mesh, floor disc, three lights, main and inset cameras."""

    def __init__(self, config: RenderConfig, faces: np.ndarray, colors: np.ndarray, vertices: np.ndarray, normals: np.ndarray) -> None:
        self.config = config
        c = config
        self.scene = pyrender.Scene(bg_color=(*c.background, 1.0), ambient_light=(c.ambient,) * 3)
        self.avatar = DynamicMesh(faces, colors, vertices, normals)
        self.avatar_node = self.scene.add(self.avatar.mesh)
        floor = _disc(radius=9.0, color=c.floor)
        self.floor_node = self.scene.add(floor)
        aspect = c.width / c.height
        self.main_camera = self.scene.add(
            pyrender.PerspectiveCamera(yfov=np.radians(c.camera_yfov_deg), aspectRatio=aspect, znear=0.3, zfar=40.0)
        )
        self.inset_camera = self.scene.add(
            pyrender.PerspectiveCamera(yfov=np.radians(c.inset_yfov_deg), aspectRatio=1.0, znear=0.05, zfar=10.0)
        )
        self.key = self.scene.add(pyrender.DirectionalLight(color=(1.0, 0.97, 0.92), intensity=c.key_light))
        self.fill = self.scene.add(pyrender.DirectionalLight(color=(0.85, 0.9, 1.0), intensity=c.fill_light))

    def set_stage(self, heading: np.ndarray, floor_y: float) -> None:
        """Orient the lights for a camera looking along ``-heading`` (unit xz vector)."""
        fwd = np.array([heading[0], 0.0, heading[1]])
        right = np.cross([0.0, 1.0, 0.0], fwd)  # the character's left = camera's right
        key_dir = fwd + 0.9 * np.array([0, 1.0, 0]) - 0.6 * right  # from camera-left, above
        fill_dir = fwd + 0.2 * np.array([0, 1.0, 0]) + 0.9 * right
        self.scene.set_pose(self.key, look_at(key_dir, np.zeros(3)))
        self.scene.set_pose(self.fill, look_at(fill_dir, np.zeros(3)))
        self._floor_y = floor_y

    def set_frame(self, gl: OffscreenContext, vertices: np.ndarray, normals: np.ndarray, main_pose: np.ndarray, inset_pose: np.ndarray, root_xz: np.ndarray) -> None:
        """Upload one frame's avatar and place the cameras and the floor."""
        self.avatar.update(gl, vertices, normals)
        self.scene.set_pose(self.main_camera, main_pose)
        self.scene.set_pose(self.inset_camera, inset_pose)
        floor = np.eye(4)
        floor[:3, 3] = (root_xz[0], self._floor_y, root_xz[1])
        self.scene.set_pose(self.floor_node, floor)

    def render_main(self, gl: OffscreenContext) -> np.ndarray:
        """``(height, width, 3)`` full-body view."""
        self.scene.main_camera_node = self.main_camera
        self.scene.bg_color = np.array((*self.config.background, 1.0))
        return gl.render(self.scene, self.config.width, self.config.height)

    def render_inset(self, gl: OffscreenContext, size: int) -> np.ndarray:
        """``(size, size, 3)`` face close-up."""
        self.scene.main_camera_node = self.inset_camera
        self.scene.bg_color = np.array((*self.config.inset_background, 1.0))
        return gl.render(self.scene, size, size)


def _disc(radius: float, color, n: int = 48) -> pyrender.Mesh:
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    verts = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([radius * np.cos(ang), np.zeros(n), radius * np.sin(ang)], 1)])
    faces = np.array([[0, 1 + (i + 1) % n, 1 + i] for i in range(n)], dtype=np.int32)
    normals = np.tile([0.0, 1.0, 0.0], (n + 1, 1))
    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=(*color, 1.0), metallicFactor=0.0, roughnessFactor=1.0)
    prim = pyrender.Primitive(positions=verts, normals=normals, indices=faces, material=material)
    return pyrender.Mesh([prim])
