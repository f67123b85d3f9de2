"""sRGB base-colour textures for pyrender, and the per-context cache that shares their uploads."""

from __future__ import annotations

import numpy as np
import pyrender
from OpenGL import GL


class SrgbTexture(pyrender.Texture):
    """A base-colour texture stored as sRGB (``GL_SRGB8_ALPHA8``): sampling returns linear light."""

    internal_format = GL.GL_SRGB8_ALPHA8

    def _add_to_context(self) -> None:
        super()._add_to_context()
        data = np.ascontiguousarray(np.flip(self.source, axis=0))
        GL.glBindTexture(GL.GL_TEXTURE_2D, self._texid)
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, self.internal_format, data.shape[1], data.shape[0], 0,
                        GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, data)
        GL.glGenerateMipmap(GL.GL_TEXTURE_2D)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)


class LinearTexture(SrgbTexture):
    """A data texture (a normal map) stored as plain ``GL_RGBA8``: sampling returns the bytes / 255."""

    internal_format = GL.GL_RGBA8


def texture(image: np.ndarray, srgb: bool = True) -> SrgbTexture:
    """A repeating, mipmapped texture of an ``(H, W, 3|4)`` uint8 image: sRGB colour, or linear
    data (``srgb=False``)."""
    image = np.asarray(image)
    if image.shape[-1] == 3:
        image = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=-1)
    sampler = pyrender.Sampler(magFilter=GL.GL_LINEAR, minFilter=GL.GL_LINEAR_MIPMAP_LINEAR,
                               wrapS=GL.GL_REPEAT, wrapT=GL.GL_REPEAT)
    kind = SrgbTexture if srgb else LinearTexture
    return kind(source=np.ascontiguousarray(image, dtype=np.uint8), source_channels="RGBA", sampler=sampler)


class TextureCache:
    """One :class:`SrgbTexture` per image array (by identity, the array kept alive), so the sides,
    their head-only copies and, in one GL context, every pair share each texture's upload."""

    def __init__(self) -> None:
        self._by_id: dict[tuple[int, bool], tuple[np.ndarray, SrgbTexture]] = {}

    def get(self, image: np.ndarray, srgb: bool = True) -> SrgbTexture:
        key = (id(image), srgb)
        hit = self._by_id.get(key)
        if hit is None or hit[0] is not image:
            hit = self._by_id[key] = (image, texture(image, srgb))
        return hit[1]
