"""Facial motion generator G: a transformer decoder over [style, body content] with the body
content as memory and a linear head to the 53-dim face."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from b2f.model.config import B2FConfig
from b2f.model.layers import biased_causal_mask, causal_block_mask, diagonal_block_mask


@dataclass
class GeneratorOutput:
    """face (B, T, 53); tgt, memory and hidden (B, T, decoder_dim) are the decoder's input,
    memory and output."""

    face: torch.Tensor
    tgt: torch.Tensor
    memory: torch.Tensor
    hidden: torch.Tensor


class Generator(nn.Module):
    """G: style ``(B, S)`` + content ``(B, T, C)`` -> face ``(B, T, 53)``, ``S = cfg.style_code_dim``.

    The style is projected (``style_proj_dim > 0``; the authors' code has no projection), repeated
    over time and concatenated with the content; memory = Linear(content). Self-attention uses
    FaceFormer's biased causal mask (period ``bias_period``), cross-attention is causal in time.
    With ``decoder_axis == "batch"`` the authors' layout is reproduced: attention runs across the
    samples of the batch (the mask's axis), with cross-attention limited to the same sample, so
    at B=1 the decoder is a per-frame function. With ``causal_window > 0`` both attentions
    also stop ``causal_window`` frames back. With ``style_rest_face`` (F20) the code's last
    ``face_dim`` entries (the reference's resting face) are also added to the head's output
    through ``rest_map`` (initialised to the identity).
    """

    def __init__(self, cfg: B2FConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.style_proj = nn.Linear(cfg.style_code_dim, cfg.style_proj_dim) if cfg.style_proj_dim else nn.Identity()
        self.memory_proj = nn.Linear(cfg.content_dim, cfg.decoder_dim)
        layer = nn.TransformerDecoderLayer(
            cfg.decoder_dim, cfg.decoder_heads, dim_feedforward=cfg.decoder_ff,
            dropout=cfg.decoder_dropout, activation="relu", batch_first=True)
        self.decoder = nn.TransformerDecoder(layer, cfg.decoder_layers)
        self.head = nn.Linear(cfg.decoder_dim, cfg.face_dim)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        if cfg.style_rest_face:
            self.rest_map = nn.Linear(cfg.face_dim, cfg.face_dim)
            nn.init.eye_(self.rest_map.weight)
            nn.init.zeros_(self.rest_map.bias)
        if cfg.normalize_face:  # normalize_face: the head predicts standardised faces (zero = mean face)
            self.register_buffer("face_mean", torch.zeros(cfg.face_dim))
            self.register_buffer("face_std", torch.ones(cfg.face_dim))

    def denorm(self, x: torch.Tensor) -> torch.Tensor:
        """Head output -> face in data units (identity without ``normalize_face``)."""
        if self.cfg.normalize_face:
            return x * self.face_std + self.face_mean
        return x

    def rest_offset(self, style: torch.Tensor) -> torch.Tensor | None:
        """``(B, 1, 53)`` the resting face's share of the head output (F20), or None without it."""
        if not self.cfg.style_rest_face:
            return None
        return self.rest_map(style[:, -self.cfg.face_dim:])[:, None, :]

    def output(self, hidden: torch.Tensor, style: torch.Tensor) -> torch.Tensor:
        """Decoder output ``(B, T, E)`` -> face ``(B, T, 53)`` in data units."""
        y = self.head(hidden)
        rest = self.rest_offset(style)
        return self.denorm(y if rest is None else y + rest)

    def inputs(self, content: torch.Tensor, style: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Decoder target and memory, each ``(B, T, decoder_dim)``."""
        s = self.style_proj(style)[:, None, :].expand(-1, content.shape[1], -1)
        return torch.cat([s, content], dim=-1), self.memory_proj(content)

    def _masks(self, n: int, length: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        heads, window = self.cfg.decoder_heads, self.cfg.causal_window
        self_mask = biased_causal_mask(heads, length, self.cfg.bias_period, window).to(device)
        self_mask = self_mask.repeat(n, 1, 1)  # (n * heads, L, L)
        if self.cfg.decoder_axis == "batch":
            cross = diagonal_block_mask(length)
        else:
            cross = causal_block_mask(length, window)
        return self_mask, cross.to(device)

    def forward(self, content: torch.Tensor, style: torch.Tensor) -> GeneratorOutput:
        """content (B, T, C), style (B, D*K) -> :class:`GeneratorOutput`."""
        tgt, memory = self.inputs(content, style)
        if self.cfg.decoder_axis == "batch":
            t_, m_ = tgt.transpose(0, 1), memory.transpose(0, 1)  # (T, B, E): attention over B
        else:
            t_, m_ = tgt, memory
        self_mask, cross_mask = self._masks(t_.shape[0], t_.shape[1], tgt.device)
        h = self.decoder(t_, m_, tgt_mask=self_mask, memory_mask=cross_mask)
        if self.cfg.decoder_axis == "batch":
            h = h.transpose(0, 1)
        return GeneratorOutput(self.output(h, style), tgt, memory, h)

    def forward_last(self, content: torch.Tensor, style: torch.Tensor) -> torch.Tensor:
        """Face of the last frame only, ``(B, 1, 53)``, equal to ``forward(...).face[:, -1:]``."""
        if self.cfg.decoder_axis == "batch":
            if content.shape[0] != 1:
                raise ValueError("the faithful decoder is per-frame only at batch size 1")
            return self.forward(content[:, -1:], style).face
        tgt, memory = self.inputs(content, style)
        layers = self.decoder.layers
        length = tgt.shape[1]
        self_mask, cross_mask = self._masks(tgt.shape[0], length, tgt.device)
        for layer in layers[:-1]:
            tgt = layer(tgt, memory, tgt_mask=self_mask, memory_mask=cross_mask)
        last = layers[-1]
        q = tgt[:, -1:]
        sm = self_mask[:, -1:, :]  # (B * heads, 1, L)
        a = last.self_attn(q, tgt, tgt, attn_mask=sm, need_weights=False)[0]
        x = last.norm1(q + last.dropout1(a))
        c = last.multihead_attn(x, memory, memory, attn_mask=cross_mask[-1:], need_weights=False)[0]
        x = last.norm2(x + last.dropout2(c))
        f = last.linear2(last.dropout(last.activation(last.linear1(x))))
        return self.output(last.norm3(x + last.dropout3(f)), style)
