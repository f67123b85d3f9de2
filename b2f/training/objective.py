"""What one update minimises (:class:`Objective`, one DDP forward per update) and the learning-rate
schedule (:func:`lr_factor`), as :mod:`b2f.training.train` uses them."""

from __future__ import annotations

import math

import torch
from torch import nn

from b2f.model import B2F, B2FOutput
from b2f.model.config import B2FConfig
from b2f.training.dataset import Batch
from b2f.training.losses import LossTerms, b2f_loss


class Objective(nn.Module):
    """Wraps the network so one DDP forward computes a whole update's loss."""

    def __init__(self, model: B2F, fuse: bool = True) -> None:
        super().__init__()
        self.model = model
        self.fuse = fuse

    def forward(self, own: Batch, other_style: torch.Tensor, progress: float) -> LossTerms:
        m = self.model
        cross = bool(m.cfg.w_cross_content or m.cfg.w_cross_style)
        # the fixed variant is per-sample, so the own and crossed passes share one call per module;
        # the faithful one mixes samples (batch-axis bugs) and must see each batch alone.
        if (self.fuse and cross and m.cfg.decoder_axis == "time" and m.cfg.content_positions == "time"
                and other_style.shape[1] == own.style.shape[1]):
            return self._fused(own, other_style, progress)
        s_own = m.encode_style(own.style)
        content = m.encode_body(own.body)
        face_content = m.encode_face(own.face)

        def run(style_out) -> B2FOutput:
            gen = m.generator(content, style_out.embedding)
            return B2FOutput(gen.face, style_out, style_out.embedding, content, gen, face_content,
                             m.critic_face(gen.face), m.critic_style(gen.face))

        out_own = run(s_own)
        crossed = run(m.encode_style(other_style)) if cross else None
        return b2f_loss(m.cfg, own.face, out_own, crossed, progress, m.face_scale())

    def _fused(self, own: Batch, other_style: torch.Tensor, progress: float) -> LossTerms:
        m = self.model
        n = own.body.shape[0]
        styles = m.encode_style(torch.cat([own.style, other_style]))  # (2B, ...)
        content = m.encode_body(own.body)
        gen = m.generator(torch.cat([content, content]), styles.embedding)
        faces = gen.face  # (2B, T, 53): own style, then the other batch's
        if m.cfg.critic_consistency:
            fc = torch.cat([m.encode_face(own.face), m.critic_face(faces)])  # (3B, T, C)
        else:
            fc = m.encode_face(torch.cat([own.face, faces]))  # (3B, T, C)
        out_styles = m.critic_style(faces)

        def part(s, i):
            sl = slice(i * n, (i + 1) * n)
            return type(s)(**{k: (v[sl] if isinstance(v, torch.Tensor) and v.dim() else v)
                              for k, v in s.__dict__.items()})

        outs = []
        for i in (0, 1):
            sl = slice(i * n, (i + 1) * n)
            g = type(gen)(faces[sl], gen.tgt[sl], gen.memory[sl], gen.hidden[sl])
            outs.append(B2FOutput(faces[sl], part(styles, i), styles.embedding[sl], content, g, fc[:n],
                                  fc[(i + 1) * n:(i + 2) * n], part(out_styles, i)))
        return b2f_loss(m.cfg, own.face, outs[0], outs[1], progress, m.face_scale())


def lr_factor(cfg: B2FConfig, progress: float) -> float:
    """Learning-rate multiplier at training progress in [0, 1).

    Fixed: linear warm-up over ``lr_warmup``, then cosine decay to ``lr_final`` (``lr_schedule="cosine"``), or
    constant (the paper). Faithful: the authors' cosine warm restarts (T_0 = 50, T_mult = 2 over
    150 loop epochs), mapped onto training progress.
    """
    if not cfg.faithful:
        if cfg.lr_schedule == "constant":
            return 1.0
        if progress < cfg.lr_warmup:
            return (progress + 1e-3) / cfg.lr_warmup
        rest = (progress - cfg.lr_warmup) / max(1e-9, 1.0 - cfg.lr_warmup)
        return cfg.lr_final + (1.0 - cfg.lr_final) * 0.5 * (1 + math.cos(math.pi * min(1.0, rest)))
    e = progress * 150.0
    pos, length = (e, 50.0) if e < 50 else (e - 50.0, 100.0)
    return 0.5 * (1 + math.cos(math.pi * pos / length))
