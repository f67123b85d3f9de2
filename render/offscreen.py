"""The offscreen GL context that renders pyrender scenes into our own sRGB (multisampled) framebuffers.

Every view renders into our own framebuffer with an sRGB colour buffer (``GL_FRAMEBUFFER_SRGB``):
textures are uploaded as sRGB, the shader works in linear light and the hardware encodes sRGB on
write, so blending and the multisample resolve average linear light.

Two pyrender 0.1.45 quirks are handled here (both pinned by the install):

* under OSMesa, PyOpenGL returns a new context handle object on every call, so pyrender's
  shader cache (keyed by that handle) missed on every draw and recompiled the shaders (~0.5 s a
  frame); :class:`_StableProgramCache` keys programs by shader names and defines only (one
  context per renderer), swaps in our ``flat.frag`` (alpha modes, see ``render/shaders``) and
  gives each program a uniform-location cache (``render.uniforms``).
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

from render.srgb import srgb_to_linear
from render.textures import TextureCache
from render.uniforms import cache_uniform_locations

logger = logging.getLogger(__name__)

_SHADERS = Path(__file__).with_name("shaders")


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
            cache_uniform_locations(program)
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
                lights = getattr(primitive.material, "b2f_lights", None)
                if lights is not None:  # a normal-mapped part: lit per pixel by the scene's rig
                    for name, value in lights().items():
                        program.set_uniform(name, value)
                    program.set_uniform("normal_scale", float(primitive.material.b2f_normal_scale))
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
