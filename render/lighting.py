"""Three-point per-vertex lighting of the avatar in linear light, computed on the CPU."""

from __future__ import annotations

import numpy as np

from render.config import RenderConfig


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

    def uniforms(self) -> dict[str, np.ndarray | float]:
        """The same rig as shader uniforms, for parts lit per pixel (normal-mapped: ``flat.frag``)."""
        c = self.config
        f32 = np.float32
        return {"light_key_dir": self.key.astype(f32), "light_fill_dir": self.fill.astype(f32),
                "light_rim_dir": self.rim.astype(f32), "light_key": (c.key_light * self.KEY_TINT).astype(f32),
                "light_fill": (c.fill_light * self.FILL_TINT).astype(f32), "light_rim": float(c.rim_light),
                "light_ambient": float(c.ambient)}

    def shade(self, albedo: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """``(N, 4)`` lit linear colours from linear ``albedo (N, 4)`` and unit ``normals (N, 3)``."""
        out = albedo.copy()
        out[:, :3] = np.minimum(albedo[:, :3] * self.light(normals), 1.0)
        return out
