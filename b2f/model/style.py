"""Facial style encoder E_s and its three latent heads (Gumbel categorical, Gaussian VAE, VQ).

Backbone (paper supplement §2, OFFICIAL_B2F.md §2.1): two Conv1d(k=3) + ReLU + LayerNorm
(+ Dropout) blocks, sinusoidal positions, one FastSpeech feed-forward transformer block
(self-attention + two position-wise convs, post-norm residuals), mean over time.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from b2f.model.config import B2FConfig
from b2f.model.layers import SinusoidalPositions


@dataclass
class StyleOutput:
    """Result of :class:`StyleEncoder`.

    embedding : (B, D*K) the style code fed to the generator; (B, D*K + 53) with the resting-face
        path (``style_rest_face``): the categorical code, then the reference's time-mean face.
    logits : (B, D, K) categorical logits (Gumbel), the Gaussian mean (VAE) or the pre-quantised
        vectors (VQ) reshaped to (B, D, K).
    pooled : (B, D*K) the time-mean of the backbone output.
    logvar : (B, D*K) Gaussian log-variance (VAE only).
    prior_loss : scalar regulariser of the VAE (KL to N(0, I)) or VQ (codebook + commitment)
        head; ``None`` for Gumbel (its KL to uniform is computed from ``logits``).
    """

    embedding: torch.Tensor
    logits: torch.Tensor
    pooled: torch.Tensor
    logvar: torch.Tensor | None = None
    prior_loss: torch.Tensor | None = None


def gumbel_noise_like(x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """Gumbel(0, 1) noise drawn as ``F.gumbel_softmax`` does: ``-log(Exp(1))``."""
    e = torch.empty_like(x).exponential_(generator=generator)
    return -e.log()


def gumbel_softmax(logits: torch.Tensor, tau: float, hard: bool = False,
                   noise: torch.Tensor | None = None) -> torch.Tensor:
    """``softmax((logits + g) / tau)`` over the last axis, g Gumbel noise (given or drawn).

    ``hard=True`` returns exact one-hots of the soft sample's argmax with the soft sample's
    gradient (straight-through), as ``torch.nn.functional.gumbel_softmax`` does.
    """
    g = gumbel_noise_like(logits) if noise is None else noise
    y = ((logits + g) / tau).softmax(dim=-1)
    if not hard:
        return y
    onehot = F.one_hot(y.argmax(dim=-1), logits.shape[-1]).to(y.dtype)
    return onehot - y.detach() + y


def argmax_onehot(logits: torch.Tensor) -> torch.Tensor:
    """Deterministic one-hots ``one_hot(argmax(logits))`` over the last axis."""
    return F.one_hot(logits.argmax(dim=-1), logits.shape[-1]).to(logits.dtype)


class ConvNormBlock(nn.Module):
    """Conv1d(k=3, pad 1) -> ReLU -> LayerNorm -> Dropout on ``(B, U, C)``."""

    def __init__(self, c_in: int, c_out: int, dropout: float) -> None:
        super().__init__()
        self.conv = nn.Conv1d(c_in, c_out, kernel_size=3, padding=1)
        self.norm = nn.LayerNorm(c_out)
        self.drop = nn.Dropout(dropout)
        nn.init.xavier_uniform_(self.conv.weight, gain=nn.init.calculate_gain("relu"))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.conv(x.transpose(1, 2)).transpose(1, 2).relu()  # (B, U, c_out)
        return self.drop(self.norm(h))


class FFTBlock(nn.Module):
    """FastSpeech feed-forward transformer block, post-norm, on ``(B, U, C)``."""

    def __init__(self, width: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(width, heads, dropout=dropout, batch_first=True)
        self.attn_drop = nn.Dropout(dropout)
        self.attn_norm = nn.LayerNorm(width)
        self.ff1 = nn.Conv1d(width, width, kernel_size=3, padding=1)
        self.ff2 = nn.Conv1d(width, width, kernel_size=3, padding=1)
        self.ff_drop = nn.Dropout(dropout)
        self.ff_norm = nn.LayerNorm(width)
        nn.init.xavier_uniform_(self.ff1.weight, gain=nn.init.calculate_gain("relu"))
        nn.init.xavier_uniform_(self.ff2.weight, gain=1.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a, _ = self.attn(x, x, x, need_weights=False)
        h = self.attn_norm(x + self.attn_drop(a))
        f = self.ff2(self.ff1(h.transpose(1, 2)).relu()).transpose(1, 2)
        return self.ff_norm(h + self.ff_drop(f))


class StyleEncoder(nn.Module):
    """E_s: style reference ``(B, U, 53)`` -> :class:`StyleOutput` with a ``(B, D*K)`` code."""

    def __init__(self, cfg: B2FConfig) -> None:
        super().__init__()
        self.cfg = cfg
        width = cfg.style_width or cfg.style_dim
        self.block1 = ConvNormBlock(cfg.face_dim, cfg.style_hidden, cfg.style_conv_dropout)
        self.block2 = ConvNormBlock(cfg.style_hidden, width, cfg.style_conv_dropout)
        self.positions = SinusoidalPositions(width, cfg.pe_max_len)
        self.fft = FFTBlock(width, cfg.style_heads, cfg.style_attn_dropout)
        self.to_logits = nn.Linear(width, cfg.style_dim) if width != cfg.style_dim else None
        if cfg.style_kind == "vae":
            self.mu = nn.Linear(cfg.style_dim, cfg.style_dim)
            self.logvar = nn.Linear(cfg.style_dim, cfg.style_dim)
        elif cfg.style_kind == "vq":
            self.codebook = nn.Parameter(torch.randn(cfg.vq_codes, cfg.style_classes) * 0.5)

    def pooled(self, style: torch.Tensor) -> torch.Tensor:
        """Backbone and time mean: ``(B, U, 53)`` -> ``(B, D*K)``."""
        h = self.block2(self.block1(style))  # (B, U, D*K)
        h = h + self.positions.table(h.shape[1])
        pooled = self.fft(h).mean(dim=1)
        return self.to_logits(pooled) if self.to_logits is not None else pooled

    def forward(self, style: torch.Tensor, *, mode: str | None = None, tau: float | None = None,
                noise: torch.Tensor | None = None, hard: bool = False) -> StyleOutput:
        """Encode a style reference.

        Parameters
        ----------
        style : (B, U, 53) faces, internal order.
        mode : "sample" (Gumbel-softmax at ``tau``), "argmax" (exact one-hots) or None =
            "sample" in training, ``cfg.style_infer_mode`` in eval.
        tau : temperature; default ``gumbel_tau_train`` in training, ``gumbel_tau_infer`` in eval.
        noise : (B, D, K) Gumbel noise to use instead of drawing it (conformance tests).
        hard : straight-through one-hots of the sample.
        """
        out = self._encode(style, mode, tau, noise, hard)
        if self.cfg.style_rest_face:  # F20: the reference's resting face rides along with the code
            out.embedding = torch.cat([out.embedding, style.mean(dim=1)], dim=-1)  # (B, D*K + 53)
        return out

    def _encode(self, style: torch.Tensor, mode: str | None, tau: float | None, noise: torch.Tensor | None,
                hard: bool) -> StyleOutput:
        """The categorical (or VAE / VQ) code of :meth:`forward`, without the resting face."""
        cfg = self.cfg
        pooled = self.pooled(style)
        b = pooled.shape[0]
        if cfg.style_kind == "vae":
            mu, logvar = self.mu(pooled), self.logvar(pooled)
            z = mu + torch.randn_like(mu) * (0.5 * logvar).exp() if self.training else mu
            kl = -0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).mean()
            return StyleOutput(z, mu.view(b, cfg.style_groups, -1), pooled, logvar, kl)
        logits = pooled.view(b, cfg.style_groups, cfg.style_classes)  # (B, D, K)
        if cfg.style_kind == "vq":
            dist = (logits[..., None, :] - self.codebook).pow(2).sum(-1)  # (B, D, codes)
            q = self.codebook[dist.argmin(-1)]  # (B, D, K)
            loss = (q - logits.detach()).pow(2).mean() + 0.25 * (logits - q.detach()).pow(2).mean()
            z = logits + (q - logits).detach()
            return StyleOutput(z.reshape(b, -1), logits, pooled, None, loss)
        mode = mode or ("sample" if self.training else cfg.style_infer_mode)
        if mode == "argmax":
            y = argmax_onehot(logits)
        elif mode == "sample":
            t = tau if tau is not None else (cfg.gumbel_tau_train if self.training else cfg.gumbel_tau_infer)
            y = gumbel_softmax(logits, t, hard=hard, noise=noise)
        else:
            raise ValueError(f"unknown style mode {mode!r}")
        return StyleOutput(y.reshape(b, -1), logits, pooled)
