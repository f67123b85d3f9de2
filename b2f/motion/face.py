"""The 53-dim facial motion vector and its two orders.

Internal order (this toolkit, the paper): ``[expression 50, jaw 3]``. The authors' code uses
``[jaw 3, expression 50]`` ("official" order); convert only at that boundary. Functions work on
numpy arrays and torch tensors alike, over any leading batch shape ``(..., 53)``.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np

from contracts.face import EXPR_DIM, FACE_DIM, JAW_DIM, expression_of, jaw_of

#: clip applied to the expression coefficients when reading data (official code, §1)
EXPR_CLIP = 5.0
#: the one order map: internal index i <- official index INTERNAL_FROM_OFFICIAL[i]
#: (``[expr 50, jaw 3]`` <- ``[jaw 3, expr 50]``)
INTERNAL_FROM_OFFICIAL: list[int] = [*range(JAW_DIM, FACE_DIM), *range(JAW_DIM)]
#: the inverse map: official index i <- internal index OFFICIAL_FROM_INTERNAL[i]
OFFICIAL_FROM_INTERNAL: list[int] = sorted(range(FACE_DIM), key=INTERNAL_FROM_OFFICIAL.__getitem__)

ArrayT = TypeVar("ArrayT")


def _is_torch(x: object) -> bool:
    return type(x).__module__.startswith("torch")


def _cat(parts: list, like: object):
    if _is_torch(like):
        import torch  # torch only for tensor inputs: the numpy path stays torch-free

        return torch.cat(parts, dim=-1)
    return np.concatenate(parts, axis=-1)


def _check_width(f, width: int, what: str) -> None:
    if f.shape[-1] != width:
        raise ValueError(f"{what}: expected last dimension {width}, got shape {tuple(f.shape)}")


def split_face(f: ArrayT) -> tuple[ArrayT, ArrayT]:
    """Internal face ``(..., 53)`` -> ``(expression (..., 50), jaw (..., 3))``."""
    _check_width(f, FACE_DIM, "face vector")
    return expression_of(f), jaw_of(f)


def join_face(expr: ArrayT, jaw: ArrayT) -> ArrayT:
    """``expression (..., 50)`` and ``jaw (..., 3)`` -> internal face ``(..., 53)``."""
    _check_width(expr, EXPR_DIM, "expression")
    _check_width(jaw, JAW_DIM, "jaw")
    return _cat([expr, jaw], expr)


def to_official_order(f: ArrayT) -> ArrayT:
    """Internal ``[expr 50, jaw 3]`` -> the authors' ``[jaw 3, expr 50]``, ``(..., 53)``."""
    _check_width(f, FACE_DIM, "face vector")
    return f[..., OFFICIAL_FROM_INTERNAL]


def from_official_order(f: ArrayT) -> ArrayT:
    """The authors' ``[jaw 3, expr 50]`` -> internal ``[expr 50, jaw 3]``, ``(..., 53)``."""
    _check_width(f, FACE_DIM, "face vector (official order)")
    return f[..., INTERNAL_FROM_OFFICIAL]


def clip_expression(expr: ArrayT, limit: float = EXPR_CLIP) -> ArrayT:
    """Clip expression coefficients to ``[-limit, limit]`` (numpy or torch, any shape)."""
    if _is_torch(expr):
        return expr.clamp(-limit, limit)
    return np.clip(expr, -limit, limit)
