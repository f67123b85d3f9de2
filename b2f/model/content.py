"""Body and facial content encoders E_b and E_f (one class, two instances).

``(B, T, in_dim)`` -> optional Linear to ``width`` -> + positions -> 8 post-norm transformer
encoder layers (4 heads, GELU) -> Linear to ``content_dim`` -> unit length per frame.
With ``cfg.causal_window > 0`` no absolute positions are added and every layer attends to
the last ``causal_window`` frames only, with an ALiBi bias (``layers.alibi_band_mask``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from b2f.model.config import B2FConfig
from b2f.model.layers import SinusoidalPositions, alibi_band_mask


def _post_norm_layer(layer: nn.TransformerEncoderLayer, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``layer(h, src_mask=mask)`` spelled out, the same in training and eval: the layer's eval
    fast path (torch 2.13) gives wrong results for a per-head float mask ``(B*H, T, T)``."""
    a = layer.self_attn(h, h, h, attn_mask=mask, need_weights=False)[0]
    h = layer.norm1(h + layer.dropout1(a))
    f = layer.linear2(layer.dropout(layer.activation(layer.linear1(h))))
    return layer.norm2(h + layer.dropout2(f))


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
        if self.cfg.causal_window:  # causal window: order comes from the ALiBi bias, positions never shift
            return x
        if self.cfg.content_positions == "batch_slot":
            return x + self.positions.table(x.shape[0])[:, None, :]
        return x + self.positions.table(x.shape[1])[None]

    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        """Transformer stack output before the projection, ``(B, T, width)``."""
        h = self.add_positions(x)
        if not self.cfg.causal_window:
            return self.encoder(h)
        mask = alibi_band_mask(self.cfg.content_heads, h.shape[1], self.cfg.causal_window)
        mask = mask.to(h.device).repeat(h.shape[0], 1, 1)  # (B*H, T, T)
        for layer in self.encoder.layers:
            h = _post_norm_layer(layer, h, mask)
        return h

    def project(self, h: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.out_proj(h), dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.project(self.trunk(x))

    def forward_last(self, x: torch.Tensor) -> torch.Tensor:
        """Embedding of the last frame only, ``(B, 1, content_dim)``, equal to
        ``forward(x)[:, -1:]``: the last layer is evaluated for the last query only."""
        if self.cfg.causal_window:
            return self.forward(x)[:, -1:]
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
