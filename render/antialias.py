"""Supersampling anti-aliasing: render ``k`` times larger, area-filter in linear light."""

from __future__ import annotations

import numpy as np
import pyrender

from render.offscreen import OffscreenContext
from render.srgb import linear_to_srgb, srgb_to_linear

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
