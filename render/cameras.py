"""Camera helpers: a perspective camera that renders one window of its image, and ``look_at`` poses."""

from __future__ import annotations

import numpy as np
import pyrender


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
