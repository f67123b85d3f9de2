"""The close-up is sized on the head without its hair: a character with long hair (hair parts
hanging to the shoulders) gets the face-filling close-up a short-haired one gets."""

from __future__ import annotations

import numpy as np

from render.character.motion import _without_hair
from render.closeup import head_extent, inset_distance
from render.config import RenderConfig
from render.parts import MeshPart


class _Head:
    """A head of 0.24 m (scalp to chin) with long hair 0.30 m below the chin, facing +z."""

    def __init__(self, fit: bool) -> None:
        skin = np.array([[0.0, 0.12, 0.0], [0.0, -0.12, 0.05], [0.08, 0.0, 0.0]])
        hair = np.array([[0.0, 0.14, -0.05], [0.1, -0.42, -0.05], [-0.1, -0.42, -0.05]])
        self.vertices = np.concatenate([skin, hair]) + [0.0, 1.6, 0.0]
        parts = [MeshPart(slice(0, 3), np.array([[0, 1, 2]]), name="Wolf3D_Head"),
                 MeshPart(slice(3, 6), np.array([[3, 4, 5]]), name="Wolf3D_Hair")]
        self.head_mask = np.ones(6, bool)
        self.head_fit_mask = _without_hair(self.head_mask, parts) if fit else None

    def frame(self, i: int):
        return self.vertices, np.zeros_like(self.vertices)

    def head_center(self, i: int) -> np.ndarray:
        return np.array([0.0, 1.6, 0.0])

    def head_rotations(self) -> np.ndarray:
        return np.eye(3)[None]


def test_long_hair_does_not_shrink_the_face_in_the_close_up() -> None:
    with_hair, _ = head_extent(_Head(fit=False))
    face, middle = head_extent(_Head(fit=True))
    assert abs(with_hair - 0.56) < 1e-9 and abs(face - 0.24) < 1e-9 and abs(middle) < 1e-9
    cfg = RenderConfig()
    assert inset_distance(face, cfg) < 0.5 * inset_distance(with_hair, cfg)  # the face twice as large
    no_hair_parts = [MeshPart(slice(0, 6), np.array([[0, 1, 2]]), name="Body")]
    assert _without_hair(np.ones(6, bool), no_hair_parts) is None  # nothing named hair: the whole head
