"""The pyrender scene built once per pair, and the GL context that renders it anti-aliased.

Per side: the avatar mesh (one primitive per material part), a head-only copy of it for the face
close-up, a main and an inset camera, three soft contact-shadow blobs; shared: the floor. Per
frame only the vertex buffers (uploaded in place with ``glBufferSubData``) and node poses change.

Image pipeline (:class:`OffscreenContext`): every view renders into our own framebuffer with an
sRGB colour buffer (``GL_FRAMEBUFFER_SRGB``): textures are uploaded as sRGB, the shader works in
linear light and the hardware encodes sRGB on write, so blending and the multisample resolve
average linear light. Anti-aliasing is multisampling (``samples`` per pixel, resolved by a blit)
or supersampling (:func:`supersample`: rendered ``k`` times larger, area-filtered in linear light).

Two pyrender 0.1.45 quirks are handled here (both pinned by the install):

* under OSMesa, PyOpenGL returns a new context handle object on every call, so pyrender's
  shader cache (keyed by that handle) missed on every draw and recompiled the shaders (~0.5 s a
  frame); :class:`_StableProgramCache` keys programs by shader names and defines only (one
  context per renderer), and swaps in our ``flat.frag`` (alpha modes, see ``render/shaders``).
* pyrender binds either the window or its own (re-created whenever the size changes)
  framebuffer; :class:`OffscreenContext` binds its per-size framebuffers instead and reads colour
  only.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyrender
from OpenGL import GL
from pyrender.shader_program import ShaderProgramCache

from render.config import RenderConfig
from render.parts import MeshPart, single_part, subset_parts

logger = logging.getLogger(__name__)

_SHADERS = Path(__file__).with_name("shaders")


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """Display (sRGB) values in [0, 1] to linear light (IEC 61966-2-1)."""
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear light in [0, 1] to display (sRGB) values."""
    c = np.clip(np.asarray(c, np.float32), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055).astype(np.float32)


class _StableProgramCache(ShaderProgramCache):
    """pyrender's shader cache keyed without the (unstable under OSMesa) context handle; the
    unlit path uses ``render/shaders/flat.frag``."""

    def __init__(self, shader_dir=None) -> None:
        super().__init__(shader_dir)
        self._stable: dict[tuple, object] = {}

    def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted((defines or {}).items())))
        program = self._stable.get(key)
        if program is None:
            if fragment_shader == "flat.frag":
                fragment_shader = str(_SHADERS / "flat.frag")  # os.path.join keeps an absolute path
            program = super().get_program(vertex_shader, fragment_shader, geometry_shader, defines)
            self._stable[key] = program
        return program

    def clear(self) -> None:
        super().clear()
        self._stable = {}


@dataclass
class _Target:
    """A framebuffer of one size: multisampled (``samples > 1``) with its resolve target."""

    width: int
    height: int
    samples: int
    draw_fb: int
    read_fb: int
    buffers: list[int]


class OffscreenContext:
    """One GL context for all rendering of a process; ``with OffscreenContext(w, h) as gl:``.

    ``width x height`` is the window of the GL context (kept small: rendering goes to our own
    framebuffers of any size); ``samples`` is the multisample count (1: none); ``srgb``: an sRGB
    colour buffer (shader output is linear light).
    """

    def __init__(self, width: int, height: int, samples: int = 1, srgb: bool = True) -> None:
        self.width, self.height = width, height
        self.samples, self.srgb = samples, srgb
        self._offscreen: pyrender.OffscreenRenderer | None = None
        self._targets: dict[tuple[int, int, int], _Target] = {}
        self._bound: _Target | None = None
        self._size = (width, height)
        self.textures = TextureCache()  # textures uploaded in this context, shared by its scenes

    def __enter__(self) -> OffscreenContext:
        self._offscreen = pyrender.OffscreenRenderer(8, 8)
        inner = self._offscreen._renderer
        inner._program_cache = _StableProgramCache()
        inner._configure_forward_pass_viewport = self._configure_viewport  # bind our framebuffer
        draw = inner._bind_and_draw_primitive

        def bind_and_draw(primitive, pose, program, flags):  # BLEND parts blend display values
            ours = bool(flags & pyrender.RenderFlags.FLAT)  # flat.frag (the PBR path has no such uniform)
            blend = ours and self.srgb and primitive.material.alphaMode == "BLEND"
            if ours:
                program.set_uniform("display_blend", int(blend))
            if blend:
                GL.glDisable(GL.GL_FRAMEBUFFER_SRGB)
            try:
                draw(primitive=primitive, pose=pose, program=program, flags=flags)
            finally:
                if blend:
                    GL.glEnable(GL.GL_FRAMEBUFFER_SRGB)

        inner._bind_and_draw_primitive = bind_and_draw
        self._offscreen._platform.make_current()
        max_samples = int(GL.glGetIntegerv(GL.GL_MAX_SAMPLES))
        if self.samples > max_samples:
            logger.info("GL offers %d samples per pixel, not %d: using %d", max_samples, self.samples, max_samples)
            self.samples = max_samples
        return self

    def __exit__(self, *exc) -> None:
        if self._offscreen is not None:
            self._offscreen._platform.make_current()
            for t in self._targets.values():
                fbs = sorted({t.draw_fb, t.read_fb})
                GL.glDeleteFramebuffers(len(fbs), fbs)
                GL.glDeleteRenderbuffers(len(t.buffers), t.buffers)
            self._targets = {}
            self._offscreen.delete()
            self._offscreen = None

    def _require(self) -> pyrender.OffscreenRenderer:
        if self._offscreen is None:
            raise RuntimeError("OffscreenContext used outside its 'with' block")
        return self._offscreen

    def make_current(self) -> None:
        self._require()._platform.make_current()

    def _target(self, width: int, height: int, samples: int) -> _Target:
        key = (width, height, samples)
        if key in self._targets:
            return self._targets[key]
        colour = GL.GL_SRGB8_ALPHA8 if self.srgb else GL.GL_RGBA8

        def framebuffer(n: int) -> tuple[int, list[int]]:
            cb, db = (int(b) for b in GL.glGenRenderbuffers(2))
            for buf, fmt in ((cb, colour), (db, GL.GL_DEPTH_COMPONENT24)):
                GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, buf)
                if n > 1:
                    GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, n, fmt, width, height)
                else:
                    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, width, height)
            fb = int(GL.glGenFramebuffers(1))
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fb)
            GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, cb)
            GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, db)
            status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
            if status != GL.GL_FRAMEBUFFER_COMPLETE:
                raise RuntimeError(f"offscreen framebuffer {width}x{height}x{n} incomplete (status {status:#x})")
            return fb, [cb, db]

        draw_fb, bufs = framebuffer(samples)
        read_fb = draw_fb
        if samples > 1:
            read_fb, more = framebuffer(1)
            bufs += more
        self._targets[key] = t = _Target(width, height, samples, draw_fb, read_fb, bufs)
        return t

    def _configure_viewport(self, flags) -> None:
        t = self._bound
        w, h = self._size
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, t.draw_fb)
        if self.srgb:
            GL.glEnable(GL.GL_FRAMEBUFFER_SRGB)
        GL.glViewport(0, 0, w, h)  # the render's corner of the context-sized target
        GL.glEnable(GL.GL_SCISSOR_TEST)  # glClear and the resolve touch that corner only
        GL.glScissor(0, 0, w, h)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthMask(GL.GL_TRUE)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glDepthRange(0.0, 1.0)

    def render(self, scene: pyrender.Scene, width: int | None = None, height: int | None = None,
               flat: bool = True, samples: int | None = None) -> np.ndarray:
        """Render ``scene`` from its main camera: ``(height, width, 4)`` uint8 RGBA, sRGB-encoded
        colour (alpha 0 where nothing was drawn when the scene's ``bg_color`` alpha is 0; partial
        at anti-aliased edges). ``flat``: vertex colours and base-colour textures only
        (``RenderFlags.FLAT``), else pyrender's lit PBR shader. ``samples``: multisampling (default
        the context's).

        The scene's ``bg_color`` is a display (sRGB) colour, as everywhere in ``RenderConfig``.
        """
        off = self._require()
        width = self.width if width is None else width
        height = self.height if height is None else height
        if width > self.width or height > self.height:
            raise ValueError(f"render size {width}x{height} exceeds the context's {self.width}x{self.height}")
        off._platform.make_current()
        # one context-sized framebuffer per sample count; a render uses its bottom-left corner, so
        # renders of every size (main views, insets, sub-windows) share it
        self._bound = t = self._target(self.width, self.height, self.samples if samples is None else max(1, samples))
        self._size = (width, height)
        inner = off._renderer
        inner.viewport_width, inner.viewport_height = width, height
        bg = np.array(scene.bg_color, dtype=np.float32)
        if self.srgb:  # glClear writes linear light into the sRGB buffer: give it the linear colour
            scene.bg_color = np.concatenate([srgb_to_linear(bg[:3]), bg[3:]])
        try:
            inner.render(scene, pyrender.RenderFlags.FLAT if flat else pyrender.RenderFlags.NONE)
        finally:
            scene.bg_color = bg
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, t.draw_fb)
        if t.read_fb != t.draw_fb:  # resolve the samples (averaged in linear light)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, t.read_fb)
            GL.glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, t.read_fb)
        GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
        buf = GL.glReadPixels(0, 0, width, height, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
        GL.glDisable(GL.GL_SCISSOR_TEST)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        return np.frombuffer(buf, dtype=np.uint8).reshape(height, width, 4)[::-1]


_SRGB_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0)
_LINEAR_TO_SRGB = np.round(linear_to_srgb(np.arange(4096) / 4095.0) * 255.0).astype(np.uint8)


def downsample(rgba: np.ndarray, k: int) -> np.ndarray:
    """Area (box) filter of a ``(k H, k W, 4)`` sRGB render to ``(H, W, 4)``, averaged in linear
    light (alpha linearly)."""
    h, w = rgba.shape[0] // k, rgba.shape[1] // k
    lin = _SRGB_TO_LINEAR[rgba[..., :3]].reshape(h, k, w, k, 3).mean(axis=(1, 3))
    out = np.empty((h, w, 4), np.uint8)
    out[..., :3] = _LINEAR_TO_SRGB[np.round(lin * 4095).astype(np.int64)]
    out[..., 3] = np.round(rgba[..., 3].reshape(h, k, w, k).mean(axis=(1, 3))).astype(np.uint8)
    return out


def ssaa_factor(samples: int) -> int:
    """Per-axis supersampling factor for ``samples`` per pixel (4 -> 2 x 2, 16 -> 4 x 4)."""
    return max(1, int(round(np.sqrt(samples))))


def supersample(gl: OffscreenContext, scene: pyrender.Scene, width: int, height: int, k: int) -> np.ndarray:
    """``(height, width, 4)`` render of ``scene`` at ``k x k`` samples per pixel (supersampled)."""
    return downsample(gl.render(scene, k * width, k * height, samples=1), k) if k > 1 else gl.render(scene, width, height)


class SrgbTexture(pyrender.Texture):
    """A base-colour texture stored as sRGB (``GL_SRGB8_ALPHA8``): sampling returns linear light."""

    def _add_to_context(self) -> None:
        super()._add_to_context()
        data = np.ascontiguousarray(np.flip(self.source, axis=0))
        GL.glBindTexture(GL.GL_TEXTURE_2D, self._texid)
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_SRGB8_ALPHA8, data.shape[1], data.shape[0], 0,
                        GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, data)
        GL.glGenerateMipmap(GL.GL_TEXTURE_2D)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)


def texture(image: np.ndarray) -> SrgbTexture:
    """A repeating, mipmapped sRGB texture of an ``(H, W, 3|4)`` uint8 image."""
    image = np.asarray(image)
    if image.shape[-1] == 3:
        image = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=-1)
    sampler = pyrender.Sampler(magFilter=GL.GL_LINEAR, minFilter=GL.GL_LINEAR_MIPMAP_LINEAR,
                               wrapS=GL.GL_REPEAT, wrapT=GL.GL_REPEAT)
    return SrgbTexture(source=np.ascontiguousarray(image, dtype=np.uint8), source_channels="RGBA", sampler=sampler)


class SubwindowCamera(pyrender.PerspectiveCamera):
    """A perspective camera that can render one window of its image: with ``window = (x0, y0,
    x1, y1, W, H)`` (pixels of the full ``W x H`` image, y down) the projection maps that window
    onto the viewport, so a ``(x1 - x0) x (y1 - y0)`` render equals those pixels of the full one."""

    window: tuple[int, int, int, int, int, int] | None = None

    def get_projection_matrix(self, width=None, height=None) -> np.ndarray:
        p = super().get_projection_matrix(width, height)
        if self.window is None:
            return p
        x0, y0, x1, y1, w, h = self.window
        s = np.eye(4)
        s[0, 0], s[0, 3] = w / (x1 - x0), (w - x0 - x1) / (x1 - x0)
        s[1, 1], s[1, 3] = h / (y1 - y0), (y0 + y1 - h) / (y1 - y0)
        return s @ p


class TextureCache:
    """One :class:`SrgbTexture` per image array (by identity, the array kept alive), so the sides,
    their head-only copies and, in one GL context, every pair share each texture's upload."""

    def __init__(self) -> None:
        self._by_id: dict[int, tuple[np.ndarray, SrgbTexture]] = {}

    def get(self, image: np.ndarray) -> SrgbTexture:
        hit = self._by_id.get(id(image))
        if hit is None or hit[0] is not image:
            hit = self._by_id[id(image)] = (image, texture(image))
        return hit[1]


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


def _same_points(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


class Lighting:
    """Per-vertex (Gouraud) three-point lighting in linear light, computed on the CPU: a warm key
    from above camera-left, a cool fill from camera-right, a rim light from behind and above that
    separates the silhouette from the backdrop, and a sky/ground hemisphere ambient.

    pyrender then draws with ``RenderFlags.FLAT`` (vertex colour x texture): under llvmpipe its
    PBR fragment shader costs several times more than the whole CPU lighting of the mesh.
    """

    KEY_TINT = np.array([1.0, 0.96, 0.90], np.float32)
    FILL_TINT = np.array([0.88, 0.93, 1.0], np.float32)

    def __init__(self, config: RenderConfig, heading: np.ndarray) -> None:
        fwd = np.array([heading[0], 0.0, heading[1]])  # towards the camera
        right = np.cross([0.0, 1.0, 0.0], fwd)  # the character's left = the camera's right
        up = np.array([0.0, 1.0, 0.0])
        key = fwd + 0.9 * up - 0.7 * right
        fill = fwd + 0.2 * up + 0.9 * right
        rim = -fwd + 1.0 * up + 0.4 * right
        self.key, self.fill, self.rim = (v / np.linalg.norm(v) for v in (key, fill, rim))
        self.config = config

    def light(self, normals: np.ndarray) -> np.ndarray:
        """``(N, 3)`` linear irradiance for unit ``normals (N, 3)``."""
        c = self.config
        n = normals.astype(np.float32, copy=False)
        amb = c.ambient * (0.75 + 0.25 * n[:, 1])
        key = c.key_light * np.maximum(n @ self.key.astype(np.float32), 0.0)
        fill = c.fill_light * np.maximum(n @ self.fill.astype(np.float32), 0.0)
        rim = c.rim_light * np.maximum(n @ self.rim.astype(np.float32), 0.0) ** 2
        return amb[:, None] + key[:, None] * self.KEY_TINT + fill[:, None] * self.FILL_TINT + rim[:, None]

    def shade(self, albedo: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """``(N, 4)`` lit linear colours from linear ``albedo (N, 4)`` and unit ``normals (N, 3)``."""
        out = albedo.copy()
        out[:, :3] = np.minimum(albedo[:, :3] * self.light(normals), 1.0)
        return out


@dataclass
class _Side:
    body: DynamicMesh
    body_node: pyrender.Node
    head: DynamicMesh | None
    head_node: pyrender.Node | None
    head_vertices: np.ndarray | None
    main_camera: pyrender.Node
    inset_camera: pyrender.Node
    shadow_points: np.ndarray | None = None  # (3, 3) pelvis, left foot, right foot (world)
    vertices: np.ndarray | None = None  # (V, 3) world, the frame set last
    normals: np.ndarray | None = None
    body_faces: np.ndarray | None = None  # (F, 3) the whole mesh's triangles
    head_faces: np.ndarray | None = None  # (F', 3) the head copy's triangles (its own vertex indices)


class ShadowTexture(pyrender.Texture):
    """A linear-light RGBA8 texture whose texels change per view (:meth:`update`, in place with
    ``glTexSubImage2D``); bilinear, clamped to its edge, no mipmaps."""

    def __init__(self, image: np.ndarray) -> None:
        sampler = pyrender.Sampler(magFilter=GL.GL_LINEAR, minFilter=GL.GL_LINEAR,
                                   wrapS=GL.GL_CLAMP_TO_EDGE, wrapT=GL.GL_CLAMP_TO_EDGE)
        super().__init__(source=np.ascontiguousarray(image, np.uint8), source_channels="RGBA", sampler=sampler)

    def update(self, gl: OffscreenContext, image: np.ndarray) -> None:
        """Replace the texels with ``image (N, N, 4)`` uint8 (row 0 first, as the source)."""
        if self._texid is None:  # not uploaded yet: pyrender uploads the source on the first draw
            self.source = np.ascontiguousarray(image, np.uint8)
            return
        gl.make_current()
        data = np.ascontiguousarray(np.flip(image, axis=0))  # pyrender's upload convention
        GL.glBindTexture(GL.GL_TEXTURE_2D, self._texid)
        GL.glTexSubImage2D(GL.GL_TEXTURE_2D, 0, 0, 0, data.shape[1], data.shape[0], GL.GL_RGBA,
                           GL.GL_UNSIGNED_BYTE, data)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)


class Floor:
    """The floor: a polar grid centred under the followed root (out to 12 m) whose vertex colours
    carry the radial fall-off towards the horizon, times a shadow texture over the ``2 EXTENT``
    square around the root holding the soft contact shadow: one blob under the pelvis and one
    under each foot, fading as the foot lifts (no blending pass: on llvmpipe a blended shadow
    quad over the floor cost more than the figure). The grid is coarse (llvmpipe's multisampled
    rasteriser pays per triangle: the earlier 7k-triangle floor, dense enough to carry the
    shadow in its vertex colours, cost as much as half the figure).
    """

    #: contact-shadow blobs: body (under the pelvis) and one per foot; radius in metres
    BODY_BLOB_RADIUS = 0.45
    FOOT_BLOB_RADIUS = 0.16
    #: a foot this high above the floor casts no contact shadow
    FOOT_SHADOW_HEIGHT = 0.30
    #: the shadow texture covers [-EXTENT, EXTENT]^2 metres around the root, TEXELS^2 texels
    EXTENT = 1.6
    TEXELS = 128

    def __init__(self, color, strength: float, n_angles: int = 48) -> None:
        radii = np.array([0.0, 0.4, 0.8, 1.2, 1.6, 2.2, 3.2, 5.0, 8.0, 12.0])
        ang = np.linspace(0, 2 * np.pi, n_angles, endpoint=False)
        rr, aa = np.meshgrid(radii, ang, indexing="ij")  # (R, A)
        self.xz = np.stack([rr * np.cos(aa), rr * np.sin(aa)], -1).reshape(-1, 2).astype(np.float32)
        n_r = len(radii)
        faces = []
        for i in range(n_r - 1):
            for k in range(n_angles):
                a, b = i * n_angles + k, i * n_angles + (k + 1) % n_angles
                c, d = a + n_angles, b + n_angles
                faces += [[a, d, b], [a, c, d]]
        self.faces = np.array(faces, np.int32)
        self.vertices = np.zeros((len(self.xz), 3), np.float32)
        self.vertices[:, [0, 2]] = self.xz
        self.normals = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (len(self.xz), 1))
        fall = np.interp(np.hypot(*self.xz.T), [0.0, 12.0], [1.0, 0.8])  # soft fall-off towards the horizon
        self.base = np.ones((len(self.xz), 4), np.float32)
        self.base[:, :3] = srgb_to_linear(np.asarray(color)) * fall[:, None]
        self.strength = strength
        e, n = self.EXTENT, self.TEXELS
        # texel (row r, column q) sits at z = -e + (r + 0.5) 2e / n, x likewise; pyrender flips the
        # rows on upload, so t runs against z
        uv = np.stack([0.5 + self.xz[:, 0] / (2 * e), 0.5 - self.xz[:, 1] / (2 * e)], -1).astype(np.float32)
        centres = -e + (np.arange(n) + 0.5) * (2 * e / n)
        self.texel_x, self.texel_z = np.meshgrid(centres, centres)  # (n, n): [r, q] -> x_q, z_r
        self._lit = np.full((n, n, 4), 255, np.uint8)
        self.texture = ShadowTexture(self._lit)
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=(1.0, 1.0, 1.0, 1.0), doubleSided=True,
                                                      alphaMode="OPAQUE", baseColorTexture=self.texture)
        self.mesh = pyrender.Mesh([pyrender.Primitive(positions=self.vertices, normals=self.normals, texcoord_0=uv,
                                                      color_0=self.base, indices=self.faces, material=material)])

    def blobs(self, floor_y: float, points: np.ndarray | None) -> list[tuple[np.ndarray, float, float]]:
        """The contact shadow's blobs ``(world xz, radius, darkness)`` of ``points`` (``(3, 3)``
        world pelvis, left and right foot; ``None``: none)."""
        if points is None or self.strength <= 0:
            return []
        out = []
        for k, p in enumerate(points):
            if k == 0:
                radius, alpha = self.BODY_BLOB_RADIUS, 0.6 * self.strength
            else:
                radius = self.FOOT_BLOB_RADIUS
                alpha = self.strength * max(0.0, 1.0 - (float(p[1]) - floor_y) / self.FOOT_SHADOW_HEIGHT)
            if alpha > 0:
                out.append((np.asarray(p, np.float64)[[0, 2]], radius, alpha))
        return out

    def shadow(self, origin_xz: np.ndarray, floor_y: float, points: np.ndarray | None) -> np.ndarray:
        """``(TEXELS, TEXELS)`` float32 light factor (1: no shadow) around ``origin_xz``; the
        border texels stay 1, so the floor beyond the texture (clamped to its edge) is unshadowed."""
        n = self.TEXELS
        light = np.ones((n, n), np.float32)
        for xz, radius, alpha in self.blobs(floor_y, points):
            d2 = ((self.texel_x - (xz[0] - origin_xz[0])) ** 2 + (self.texel_z - (xz[1] - origin_xz[1])) ** 2) / radius**2
            light *= 1.0 - alpha * np.clip(1.0 - d2, 0.0, 1.0) ** 2
        light[0, :] = light[-1, :] = light[:, 0] = light[:, -1] = 1.0
        return light

    def shade(self, gl: OffscreenContext, origin_xz: np.ndarray, floor_y: float, points: np.ndarray | None) -> None:
        """Upload the contact shadow of ``points`` for a floor centred at ``origin_xz``."""
        light = self.shadow(origin_xz, floor_y, points)
        self._lit[..., :3] = np.round(255.0 * light)[..., None].astype(np.uint8)
        self.texture.update(gl, self._lit)


class StageScene:
    """One pyrender scene for all sides of a pair (pyrender re-uploads every mesh when one
    renderer alternates between scenes): per side an avatar mesh, its head-only copy and two
    cameras; a shared floor (:class:`Floor`) re-shaded per view with that side's contact shadow.
    Only the rendered side's meshes are visible in a render; the close-up sees the head-only copy
    alone.
    """

    def __init__(self, config: RenderConfig, textures: TextureCache | None = None) -> None:
        self.config = c = config
        self.textures = textures if textures is not None else TextureCache()
        self.scene = pyrender.Scene(bg_color=(*c.background, 1.0), ambient_light=(c.ambient,) * 3)
        self.floor = Floor(c.floor, c.contact_shadow)
        self.floor_node = self.scene.add(self.floor.mesh)
        self.lighting = Lighting(c, np.array([0.0, 1.0]))
        self.sides: list[_Side] = []
        self._floor_y = 0.0
        self._floor_xz = np.zeros(2)
        self._backdrops: dict[bytes, np.ndarray] = {}
        self._same: dict[tuple[int, int], bool] = {}

    # backwards-compatible views of the sides
    @property
    def avatars(self) -> list[DynamicMesh]:
        return [s.body for s in self.sides]

    @property
    def main_cameras(self) -> list[pyrender.Node]:
        return [s.main_camera for s in self.sides]

    @property
    def inset_cameras(self) -> list[pyrender.Node]:
        return [s.inset_camera for s in self.sides]

    def add_side(self, faces: np.ndarray, colors: np.ndarray, vertices: np.ndarray, normals: np.ndarray,
                 double_sided: bool = False, parts: list[MeshPart] | None = None,
                 head_mask: np.ndarray | None = None) -> int:
        """Add one side's avatar mesh and cameras; returns the side index.

        ``colors`` are display (sRGB) albedo; ``parts`` the materials (default: one opaque part,
        ``double_sided``: no back-face culling); ``head_mask (V,)`` bool marks the head's vertices,
        which the close-up camera sees alone (``None``: it sees the whole mesh).
        """
        c = self.config
        albedo = np.asarray(colors, np.float32).copy()
        albedo[:, :3] = srgb_to_linear(albedo[:, :3])
        parts = parts if parts is not None else single_part(len(vertices), faces, double_sided)
        body = DynamicMesh(faces, albedo, vertices, normals, parts=parts, textures=self.textures)
        body_node = self.scene.add(body.mesh)
        head = head_node = head_index = None
        if head_mask is not None and c.inset_head_only:
            hparts, head_index = subset_parts(parts, np.asarray(head_mask, bool))
            if hparts:
                head = DynamicMesh(faces, albedo[head_index], vertices[head_index], normals[head_index], parts=hparts,
                                   textures=self.textures)
                head_node = self.scene.add(head.mesh)
            else:
                head_index = None
        main = self.scene.add(SubwindowCamera(
            yfov=np.radians(c.camera_yfov_deg), aspectRatio=c.width / c.height, znear=0.3, zfar=40.0))
        inset = self.scene.add(SubwindowCamera(
            yfov=np.radians(c.inset_yfov_deg), aspectRatio=1.0, znear=0.05, zfar=10.0))
        self.sides.append(_Side(body, body_node, head, head_node, head_index, main, inset,
                                body_faces=np.concatenate([p.faces for p in parts]),
                                head_faces=None if head is None else np.concatenate([p.faces for p in head.parts])))
        return len(self.sides) - 1

    def set_stage(self, heading: np.ndarray, floor_y: float) -> None:
        """Orient the lights for a camera looking along ``-heading`` (unit xz vector)."""
        self.lighting = Lighting(self.config, heading)
        self._floor_y = floor_y

    def set_frame(self, gl: OffscreenContext, side: int, vertices: np.ndarray, normals: np.ndarray,
                  main_pose: np.ndarray, inset_pose: np.ndarray, shadow_points: np.ndarray | None = None) -> None:
        """Upload one frame of ``side``'s avatar (lit on the CPU) and place its cameras.

        ``shadow_points``: ``(3, 3)`` world pelvis, left and right foot, where the contact shadow
        blobs go (``None``: no contact shadow)."""
        s = self.sides[side]
        lit = self.lighting.shade(s.body.albedo, normals)
        s.body.update(gl, vertices, normals, lit)
        s.vertices, s.normals = np.array(vertices), np.array(normals)  # copies: a source may reuse its buffers
        if s.head is not None:
            h = s.head_vertices
            s.head.update(gl, vertices[h], normals[h], lit[h])
        self.scene.set_pose(s.main_camera, main_pose)
        self.scene.set_pose(s.inset_camera, inset_pose)
        s.shadow_points = shadow_points

    def _show(self, side: int | None, view: str) -> None:
        for k, s in enumerate(self.sides):
            mine = k == side
            head_only = view == "inset" and s.head is not None
            s.body.mesh.is_visible = mine and not head_only
            if s.head is not None:
                s.head.mesh.is_visible = mine and head_only
        self.floor_node.mesh.is_visible = view == "main"

    def background(self, gl: OffscreenContext, main_pose: np.ndarray, root_xz: np.ndarray) -> np.ndarray:
        """``(height, width, 4)`` the main view without avatars (sky and floor under ``main_pose``);
        the floor stays where this puts it (centred under ``root_xz``) until :meth:`set_floor`."""
        self.set_floor(root_xz)
        self._shade_floor(gl, None)
        self._show(None, "main")
        self.scene.main_camera_node = self.sides[0].main_camera if self.sides else self.scene.add(
            pyrender.PerspectiveCamera(yfov=np.radians(self.config.camera_yfov_deg)))
        self.scene.set_pose(self.scene.main_camera_node, main_pose)
        self.scene.bg_color = np.array((*self.config.background, 1.0))
        return self._render(gl, (self.config.width, self.config.height)).copy()

    def set_floor(self, root_xz: np.ndarray) -> None:
        """Centre the floor (with its radial fall-off) under ``root_xz``: with a camera that
        follows the root, the floor looks the same in every frame but for the contact shadow."""
        self._floor_xz = np.asarray(root_xz, np.float64)
        floor = np.eye(4)
        floor[:3, 3] = (root_xz[0], self._floor_y, root_xz[1])
        self.scene.set_pose(self.floor_node, floor)

    def _shade_floor(self, gl: OffscreenContext, side: int | None) -> None:
        points = None if side is None else self.sides[side].shadow_points
        self.floor.shade(gl, self._floor_xz, self._floor_y, points)

    def _render(self, gl: OffscreenContext, size: tuple[int, int]) -> np.ndarray:
        c = self.config
        if c.antialias == "ssaa":
            return supersample(gl, self.scene, *size, ssaa_factor(c.aa_samples))
        return gl.render(self.scene, *size, samples=c.aa_samples if c.antialias == "msaa" else 1)

    def render_main(self, gl: OffscreenContext, side: int, backdrop: np.ndarray | None = None,
                    root_xz: np.ndarray | None = None) -> np.ndarray:
        """``(height, width, 4)`` RGBA full-body view of ``side``: floor, contact shadow, avatar
        (``backdrop`` is accepted for older callers and not used; ``root_xz`` moves the floor).

        Only the window around the avatar and its shadow is rendered (:class:`SubwindowCamera`),
        over the empty stage seen from the same place relative to the floor (rendered once and
        kept: the floor moves with the followed root), so the rest of the side costs nothing."""
        c = self.config
        if root_xz is not None:
            self.set_floor(root_xz)
        s = self.sides[side]
        camera = s.main_camera
        pose = self.scene.get_pose(camera)
        full = self._backdrop(gl, camera, pose)
        self._shade_floor(gl, side)
        self._show(side, "main")
        self.scene.main_camera_node = camera
        self.scene.bg_color = np.array((*c.background, 1.0))
        box = self._changed_box(side, pose)
        if box is None:
            return full
        x0, y0, x1, y1 = box
        camera.camera.window = (x0, y0, x1, y1, c.width, c.height)
        try:
            full[y0:y1, x0:x1] = self._render(gl, (x1 - x0, y1 - y0))
        finally:
            camera.camera.window = None
        return full

    def render_main_like(self, gl: OffscreenContext, side: int, like: int, like_image: np.ndarray,
                         root_xz: np.ndarray | None = None) -> np.ndarray:
        """:meth:`render_main` of ``side`` given side ``like``'s main view ``like_image``: when
        both show the same body from the same camera (same mesh, camera pose, floor and shadow;
        a static or misaligned face beside the aligned one), only the window around the vertices
        that differ (the face) is rendered over a copy of ``like_image``; else a full render."""
        c = self.config
        if root_xz is not None:
            self.set_floor(root_xz)
        s, o = self.sides[side], self.sides[like]
        same = (s.vertices is not None and o.vertices is not None and s.vertices.shape == o.vertices.shape
                and np.array_equal(self.scene.get_pose(s.main_camera), self.scene.get_pose(o.main_camera))
                and _same_points(s.shadow_points, o.shadow_points) and self._same_albedo(side, like))
        if not same:
            return self.render_main(gl, side)
        moved = np.any(s.vertices != o.vertices, axis=1) | np.any(s.normals != o.normals, axis=1)
        full = like_image.copy()
        if not moved.any():
            return full
        faces = s.body_faces
        touched = faces[np.any(moved[faces], axis=1)].ravel()  # every vertex of a changed triangle
        camera = s.main_camera
        # where either side's changed triangles lie (side A's drawn pixels there are replaced)
        box = self._pixel_box(np.concatenate([s.vertices[touched], o.vertices[touched]]), self.scene.get_pose(camera))
        if box is None:
            return full
        self._shade_floor(gl, side)
        self._show(side, "main")
        self.scene.main_camera_node = camera
        self.scene.bg_color = np.array((*c.background, 1.0))
        x0, y0, x1, y1 = box
        camera.camera.window = (x0, y0, x1, y1, c.width, c.height)
        try:
            full[y0:y1, x0:x1] = self._render(gl, (x1 - x0, y1 - y0))
        finally:
            camera.camera.window = None
        return full

    def _same_albedo(self, a: int, b: int) -> bool:
        key = (a, b)
        if key not in self._same:
            x, y = self.sides[a].body, self.sides[b].body
            self._same[key] = x.albedo.shape == y.albedo.shape and bool(np.array_equal(x.albedo, y.albedo)) and all(
                p.vertices == q.vertices and np.array_equal(p.faces, q.faces) and p.image is q.image
                for p, q in zip(x.parts, y.parts, strict=False)) and len(x.parts) == len(y.parts)
        return self._same[key]

    def _backdrop(self, gl: OffscreenContext, camera: pyrender.Node, pose: np.ndarray) -> np.ndarray:
        """A copy of the empty stage (sky, unshadowed floor) from ``pose``, rendered once per
        pose relative to the floor's centre."""
        rel = pose.copy()
        rel[:3, 3] -= (self._floor_xz[0], self._floor_y, self._floor_xz[1])
        key = np.round(rel, 6).tobytes()
        if key not in self._backdrops:
            self._shade_floor(gl, None)
            self._show(None, "main")
            self.scene.main_camera_node = camera
            self.scene.bg_color = np.array((*self.config.background, 1.0))
            self._backdrops[key] = self._render(gl, (self.config.width, self.config.height)).copy()
        return self._backdrops[key].copy()

    #: pixels around the avatar's and the shadow's projected extent that are rendered too
    WINDOW_PAD = 3

    def _changed_box(self, side: int, pose: np.ndarray) -> tuple[int, int, int, int] | None:
        """``(x0, y0, x1, y1)`` of the main view that differs from the empty stage: the side's
        avatar vertices and its contact-shadow blobs (squares on the floor, one texel wider)."""
        s = self.sides[side]
        points = [] if s.vertices is None else [np.asarray(s.vertices, np.float64)]
        grow = 2 * self.floor.EXTENT / self.floor.TEXELS
        for xz, radius, _ in self.floor.blobs(self._floor_y, s.shadow_points):
            r = radius + 2 * grow
            points.append(np.array([[xz[0] + dx, self._floor_y, xz[1] + dz] for dx in (-r, r) for dz in (-r, r)]))
        if not points:
            return None
        return self._pixel_box(np.concatenate(points), pose)

    def _pixel_box(self, pts: np.ndarray, pose: np.ndarray, view: tuple[float, int, int, float] | None = None
                   ) -> tuple[int, int, int, int] | None:
        """``(x0, y0, x1, y1)`` pixels of a view (``pose``; ``view = (yfov_deg, width, height,
        znear)``, default the main view) around world ``pts (N, 3)``, ``WINDOW_PAD`` wider,
        clipped to the view; ``None`` when nothing is in view."""
        c = self.config
        yfov, width, height, near = view or (c.camera_yfov_deg, c.width, c.height, 0.3)
        cam = np.linalg.inv(pose)
        q = pts @ cam[:3, :3].T + cam[:3, 3]
        q = q[q[:, 2] < -near]  # in front of the near plane
        if not len(q):
            return None
        f = 0.5 * height / np.tan(np.radians(yfov) / 2)
        x = width / 2 + f * q[:, 0] / -q[:, 2]
        y = height / 2 - f * q[:, 1] / -q[:, 2]
        pad = self.WINDOW_PAD
        x0, y0 = max(0, int(np.floor(x.min())) - pad), max(0, int(np.floor(y.min())) - pad)
        x1, y1 = min(width, int(np.ceil(x.max())) + pad), min(height, int(np.ceil(y.max())) + pad)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def render_inset_like(self, gl: OffscreenContext, side: int, like: int, like_image: np.ndarray,
                          size: int) -> np.ndarray:
        """:meth:`render_inset` of ``side`` given side ``like``'s close-up ``like_image``: when
        both close-up cameras and meshes agree (one body), only the window around the head's
        vertices that differ (the face's moving parts) is rendered over a copy; else a full render."""
        s, o = self.sides[side], self.sides[like]
        camera = s.inset_camera
        pose = self.scene.get_pose(camera)
        same = (s.vertices is not None and o.vertices is not None and s.vertices.shape == o.vertices.shape
                and like_image.shape[:2] == (size, size)
                and np.array_equal(pose, self.scene.get_pose(o.inset_camera)) and self._same_albedo(side, like))
        if not same:
            return self.render_inset(gl, side, size)
        idx = s.head_vertices if s.head is not None else slice(None)
        faces = s.head_faces if s.head is not None else s.body_faces
        v = s.vertices[idx]
        moved = np.any(v != o.vertices[idx], axis=1) | np.any(s.normals[idx] != o.normals[idx], axis=1)
        full = like_image.copy()
        if not moved.any():
            return full
        touched = faces[np.any(moved[faces], axis=1)].ravel()
        box = self._pixel_box(np.concatenate([v[touched], o.vertices[idx][touched]]), pose,
                              (self.config.inset_yfov_deg, size, size, 0.05))
        if box is None:
            return full
        self._show(side, "inset")
        self.scene.main_camera_node = camera
        self.scene.bg_color = np.array((*self.config.inset_background, 1.0))
        x0, y0, x1, y1 = box
        camera.camera.window = (x0, y0, x1, y1, size, size)
        try:
            full[y0:y1, x0:x1] = self._render(gl, (x1 - x0, y1 - y0))
        finally:
            camera.camera.window = None
        return full

    def render_inset(self, gl: OffscreenContext, side: int, size: int) -> np.ndarray:
        """``(size, size, 4)`` RGBA face close-up of ``side`` (the head alone) on the inset
        background colour, rendered at its own pixel size."""
        self._show(side, "inset")
        self.scene.main_camera_node = self.sides[side].inset_camera
        self.scene.bg_color = np.array((*self.config.inset_background, 1.0))
        return self._render(gl, (size, size))
