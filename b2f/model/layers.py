"""Layers shared by the B2F modules: the one sinusoidal positional table and the attention masks."""

from __future__ import annotations

import math

import torch
from torch import nn


class SinusoidalPositions(nn.Module):
    """Sinusoidal position table ``pe[p, 2i] = sin(p w_i)``, ``pe[p, 2i+1] = cos(p w_i)``,
    ``w_i = exp(-ln(10000) 2i / width)`` (the formula of the authors' code and FastSpeech).

    The table is a non-persistent buffer: it is recomputed on construction, never stored in a
    checkpoint.
    """

    def __init__(self, width: int, max_len: int) -> None:
        super().__init__()
        position = torch.arange(max_len, dtype=torch.float32)[:, None]
        freq = torch.exp(torch.arange(0, width, 2, dtype=torch.float32) * (-math.log(10000.0) / width))
        pe = torch.zeros(max_len, width)
        pe[:, 0::2] = torch.sin(position * freq)
        pe[:, 1::2] = torch.cos(position * freq)[:, : width // 2]
        self.register_buffer("pe", pe, persistent=False)  # (max_len, width)

    def table(self, n: int) -> torch.Tensor:
        """Positions ``0..n-1``, ``(n, width)``."""
        if n > self.pe.shape[0]:
            raise ValueError(f"sequence of {n} positions exceeds the positional table ({self.pe.shape[0]})")
        return self.pe[:n]


def same_positions(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Whether two ``(n, width)`` float32 position tables are the same sinusoid: equal to 1e-6
    plus two float32 ulps of row ``p``'s largest argument ``p w`` (``w <= 1``). ``torch.exp`` of
    the frequencies can differ by an ulp between CPUs (vectorised code paths: AVX2, AVX-512),
    which moves row ``p`` by up to ``p * 2^-23``; a different formula differs by far more."""
    if a.shape != b.shape:
        return False
    tol = 1e-6 + 2.0 * torch.arange(a.shape[0], dtype=torch.float32)[:, None] * 2.0**-23
    return bool(((a.float() - b.float()).abs() <= tol).all())


def alibi_slopes(n_heads: int) -> torch.Tensor:
    """FaceFormer/ALiBi head slopes ``2^(-8 h / n)`` for ``h = 1..n`` (n a power of two), ``(n,)``."""
    start = 2.0 ** (-8.0 / n_heads)
    return torch.tensor([start ** (h + 1) for h in range(n_heads)], dtype=torch.float32)


def _outside(length: int, window: int) -> torch.Tensor:
    """Boolean ``(length, length)``: True where key j is in the future of query i or, with
    ``window > 0``, ``window`` or more frames in its past."""
    i = torch.arange(length)[:, None]
    j = torch.arange(length)[None, :]
    out = j > i
    return out | (i - j >= window) if window > 0 else out


def biased_causal_mask(n_heads: int, length: int, period: int, window: int = 0) -> torch.Tensor:
    """FaceFormer biased causal mask ``(n_heads, length, length)``: ``-inf`` above the diagonal,
    ``-slope_h * floor((i - j) / period)`` on and below it; with ``window > 0`` also ``-inf``
    where ``i - j >= window`` (causal window: each query sees its last ``window`` frames)."""
    i = torch.arange(length)[:, None]
    j = torch.arange(length)[None, :]
    steps = torch.div(i - j, period, rounding_mode="floor").clamp(min=0).float()
    mask = -alibi_slopes(n_heads)[:, None, None] * steps  # (H, L, L)
    return mask.masked_fill(_outside(length, window)[None], float("-inf"))


def alibi_band_mask(n_heads: int, length: int, window: int) -> torch.Tensor:
    """ALiBi bias of the causal content encoders (``causal_window``), ``(n_heads, length, length)``:
    ``-slope_h * (i - j)`` for ``0 <= i - j < window``, ``-inf`` elsewhere. It depends on
    ``i - j`` only, so a frame's keys and values never change once computed (streaming cache)."""
    i = torch.arange(length)[:, None]
    j = torch.arange(length)[None, :]
    mask = -alibi_slopes(n_heads)[:, None, None] * (i - j).clamp(min=0).float()  # (H, L, L)
    return mask.masked_fill(_outside(length, window)[None], float("-inf"))


def diagonal_block_mask(length: int) -> torch.Tensor:
    """Boolean ``(length, length)``, True (blocked) everywhere except the diagonal."""
    return ~torch.eye(length, dtype=torch.bool)


def causal_block_mask(length: int, window: int = 0) -> torch.Tensor:
    """Boolean ``(length, length)``, True (blocked) above the diagonal and, with ``window > 0``,
    where ``i - j >= window``."""
    return _outside(length, window)
