"""B2F losses (paper Eq. 1-9, supplement §6) and the KL weight schedule.

Every function takes internal-order faces ``[expr 50, jaw 3]``. Definitions follow the authors'
implementation where the paper is silent (OFFICIAL_B2F.md §4): MSEs are plain means, the
consistency "L2" is the Euclidean distance of L2-normalised vectors with 1e-8 inside the root.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from b2f.model import B2FOutput, StyleOutput
from b2f.model.config import B2FConfig
from contracts.face import EXPR_DIM


def recon_terms(pred: torch.Tensor, target: torch.Tensor,
                scale: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(MSE(expr), MSE(jaw))`` over ``(B, T, 53)``; with ``scale`` ``(53,)`` the errors are
    divided by it first (``normalize_face``: standardised units)."""
    d = pred - target
    if scale is not None:
        d = d / scale
    return d[..., :EXPR_DIM].pow(2).mean(), d[..., EXPR_DIM:].pow(2).mean()


def recon_loss(pred: torch.Tensor, target: torch.Tensor, jaw_weight: float,
               scale: torch.Tensor | None = None) -> torch.Tensor:
    """``MSE(expr) + jaw_weight * MSE(jaw)`` over ``(B, T, 53)`` (see :func:`recon_terms`)."""
    expr, jaw = recon_terms(pred, target, scale)
    return expr + jaw_weight * jaw


def motion_loss(pred: torch.Tensor, target: torch.Tensor,
                scale: torch.Tensor | None = None) -> torch.Tensor:
    """The motion-amplitude term (``w_motion``): ``mean over (B, 53) of (std_t(pred) - std_t(target))^2`` over ``(B, T, 53)`` (population
    std over time; with ``scale`` in its units)."""
    if scale is not None:
        pred, target = pred / scale, target / scale
    return (pred.std(dim=1, unbiased=False) - target.std(dim=1, unbiased=False)).pow(2).mean()


def align_loss(face_content: torch.Tensor, body_content: torch.Tensor) -> torch.Tensor:
    """``1 - mean cos(E_f(F), E_b(B))`` over frames, ``(B, T, C)`` each."""
    return 1.0 - F.cosine_similarity(face_content, body_content, dim=-1, eps=1e-8).mean()


def l2_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean Euclidean distance of the L2-normalised vectors (last axis), ``sqrt(. + 1e-8)``."""
    d = F.normalize(a, dim=-1) - F.normalize(b, dim=-1)
    return (d.pow(2).sum(-1) + 1e-8).sqrt().mean()


def kl_uniform(logits: torch.Tensor) -> torch.Tensor:
    """Mean over batch and groups of ``KL(softmax(logits) || uniform)``, logits ``(B, D, K)``."""
    logq = logits.log_softmax(dim=-1)
    return ((logq.exp() * logq).sum(-1) + math.log(logits.shape[-1])).mean()


def kl_schedule(epoch: float, total: float, max_value: float = 0.3, warmup: float = 0.25,
                hold: float = 0.25) -> float:
    """Three-phase weight: linear 0 -> max over ``int(warmup*total)``, hold ``int(hold*total)``,
    linear decay to 0 at ``total`` (the authors' function; ``epoch`` may be a step count)."""
    w = int(warmup * total)
    h = int(hold * total)
    if epoch < w:
        return max_value * epoch / w
    if epoch < w + h:
        return max_value
    return max(0.0, max_value * (total - epoch) / (total - w - h))


def _style_target(s: StyleOutput, on_probs: bool) -> torch.Tensor:
    if on_probs and s.prior_loss is None:
        return s.logits.softmax(-1).flatten(1)
    return s.embedding


def style_prior(s: StyleOutput) -> torch.Tensor:
    """KL to uniform (Gumbel) or the VAE / VQ head's own regulariser."""
    return s.prior_loss if s.prior_loss is not None else kl_uniform(s.logits)


@dataclass
class LossTerms:
    """All terms of one update (unweighted) and the weighted total."""

    total: torch.Tensor
    recon: torch.Tensor
    recon_expr: torch.Tensor
    recon_jaw: torch.Tensor
    align: torch.Tensor
    kl: torch.Tensor
    consi_content: torch.Tensor
    consi_style: torch.Tensor
    cross_content: torch.Tensor
    cross_style: torch.Tensor
    motion: torch.Tensor
    w_kl: float
    w_jaw: float

    def as_floats(self) -> dict[str, float]:
        return {k: float(v.detach()) if isinstance(v, torch.Tensor) else float(v)
                for k, v in self.__dict__.items()}


def schedule_weights(cfg: B2FConfig, progress: float) -> tuple[float, float]:
    """``(w_kl, w_jaw)`` at training progress in [0, 1].

    Paper: KL follows :func:`kl_schedule`, jaw 1000. With ``kl_in_jaw_slot`` (faithful) the
    authors' slip is reproduced: the schedule is the jaw weight and KL is constant.
    """
    sched = kl_schedule(progress * 1000.0, 1000.0, cfg.kl_max)
    if cfg.kl_in_jaw_slot:
        return cfg.kl_constant, sched
    return sched, cfg.jaw_weight


def b2f_loss(cfg: B2FConfig, face: torch.Tensor, own: B2FOutput, crossed: B2FOutput | None,
             progress: float, face_scale: torch.Tensor | None = None) -> LossTerms:
    """The B2F objective for one batch.

    Parameters
    ----------
    face : (B, T, 53) face content (also the reconstruction target).
    own : training forward with the batch's own style reference.
    crossed : training forward with the other batch's style (its ``style`` is that batch's
        reference encoding); None skips the cross terms.
    progress : fraction of training done, drives the KL schedule.
    face_scale : (53,) per-coefficient std the reconstruction is measured in (``normalize_face``), or None.
    """
    w_kl, w_jaw = schedule_weights(cfg, progress)
    on_probs = cfg.style_consistency_on_probs
    expr, jaw = recon_terms(own.face, face, face_scale)
    recon = expr + w_jaw * jaw
    align = align_loss(own.face_content, own.body_content)
    kl = style_prior(own.style)
    critic = cfg.critic_consistency
    fc_target = own.face_content.detach() if critic else own.face_content

    def target(s: StyleOutput) -> torch.Tensor:
        t = _style_target(s, on_probs)
        return t.detach() if critic else t

    c_content = l2_distance(fc_target, own.output_face_content)
    c_style = l2_distance(target(own.style), _style_target(own.output_style, on_probs))
    zero = face.new_zeros(())
    x_content = x_style = zero
    if crossed is not None:
        x_content = l2_distance(fc_target, crossed.output_face_content)
        x_style = l2_distance(target(crossed.style),
                              _style_target(crossed.output_style, on_probs))
    motion = motion_loss(own.face, face, face_scale) if cfg.w_motion else zero
    total = (cfg.w_recon * recon + cfg.w_align * align + w_kl * kl
             + cfg.w_consi_content * c_content + cfg.w_consi_style * c_style
             + cfg.w_cross_content * x_content + cfg.w_cross_style * x_style
             + cfg.w_motion * motion)
    return LossTerms(total, recon, expr, jaw, align, kl, c_content, c_style, x_content, x_style,
                     motion, w_kl, w_jaw)
