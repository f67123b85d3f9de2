"""Frame rate and the layout of the 53-dim face vector (internal order ``[expression 50, jaw 3]``).

The split helpers slice; they work on anything that slices like a sequence or an array (lists,
tuples, numpy arrays, torch tensors) without importing numpy. Arrays are split over their last
axis, ``(..., 53)`` -> ``(..., 50)`` / ``(..., 3)``; a plain sequence is one frame.
"""

from __future__ import annotations

from typing import TypeVar

#: frames per second of every body clip, face track and stimulus video in this toolkit
FPS = 30
#: FLAME expression coefficients in the face vector
EXPR_DIM = 50
#: jaw axis-angle in the face vector
JAW_DIM = 3
#: the whole face vector
FACE_DIM = EXPR_DIM + JAW_DIM  # 53

T = TypeVar("T")


def expression_of(face: T) -> T:
    """The expression part of a face ``(..., 53)`` -> ``(..., 50)`` (a view where slicing gives one)."""
    return face[..., :EXPR_DIM] if hasattr(face, "shape") else face[:EXPR_DIM]  # type: ignore[index]


def jaw_of(face: T) -> T:
    """The jaw part of a face ``(..., 53)`` -> ``(..., 3)``."""
    return face[..., EXPR_DIM:FACE_DIM] if hasattr(face, "shape") else face[EXPR_DIM:FACE_DIM]  # type: ignore[index]
