"""The stage floor: a coarse polar grid with its soft contact shadow in a per-view texture."""

from __future__ import annotations

import numpy as np
import pyrender
from OpenGL import GL

from render.offscreen import OffscreenContext
from render.srgb import srgb_to_linear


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
