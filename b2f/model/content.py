"""Body and facial content encoders E_b and E_f (one class, two instances).

``(B, T, in_dim)`` -> optional Linear to ``width`` -> + positions -> 8 post-norm transformer
encoder layers (4 heads, GELU) -> Linear to ``content_dim`` -> unit length per frame.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from b2f.config import B2FConfig
from b2f.model.layers import SinusoidalPositions


class ContentEncoder(nn.Module):
    """Per-frame content embeddings ``(B, T, in_dim)`` -> ``(B, T, content_dim)``, unit norm.

    ``cfg.content_positions == "time"`` adds position t to frame t; ``"batch_slot"`` reproduces
    the authors' indexing bug (sample b gets ``pe[b]`` on every frame, OFFICIAL_B2F.md §2.2).
    """

    def __init__(self, cfg: B2FConfig, in_dim: int, width: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.in_proj = nn.Linear(in_dim, width) if in_dim != width else None
        self.positions = SinusoidalPositions(width, cfg.pe_max_len)
        layer = nn.TransformerEncoderLayer(
            width, cfg.content_heads, dim_feedforward=cfg.content_ff, dropout=cfg.content_dropout,
            activation="gelu", batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, cfg.content_layers, enable_nested_tensor=False)
        self.out_proj = nn.Linear(width, cfg.content_dim)

    def add_positions(self, x: torch.Tensor) -> torch.Tensor:
        """Project and add positions: ``(B, T, in_dim)`` -> ``(B, T, width)``."""
        if self.in_proj is not None:
            x = self.in_proj(x)
        if self.cfg.content_positions == "batch_slot":
            return x + self.positions.table(x.shape[0])[:, None, :]
        return x + self.positions.table(x.shape[1])[None]

    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        """Transformer stack output before the projection, ``(B, T, width)``."""
        return self.encoder(self.add_positions(x))

    def project(self, h: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.out_proj(h), dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.project(self.trunk(x))

    def forward_last(self, x: torch.Tensor) -> torch.Tensor:
        """Embedding of the last frame only, ``(B, 1, content_dim)``, equal to
        ``forward(x)[:, -1:]``: the last layer is evaluated for the last query only."""
        h = self.add_positions(x)
        layers = self.encoder.layers
        for layer in layers[:-1]:
            h = layer(h)
        last = layers[-1]
        q = h[:, -1:]
        a = last.self_attn(q, h, h, need_weights=False)[0]
        q = last.norm1(q + last.dropout1(a))
        f = last.linear2(last.dropout(last.activation(last.linear1(q))))
        return self.project(last.norm2(q + last.dropout2(f)))
