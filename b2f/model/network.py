"""The B2F network: style encoder, body and face content encoders, generator."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.func import functional_call

from b2f.model.config import B2FConfig
from b2f.model.content import ContentEncoder
from b2f.model.generator import Generator, GeneratorOutput
from b2f.model.style import StyleEncoder, StyleOutput


@dataclass
class B2FOutput:
    """Result of :meth:`B2F.forward`.

    face : (B, T, 53) generated face, internal order ``[expr 50, jaw 3]``.
    style : the reference's :class:`StyleOutput` (``None`` when an embedding was given).
    style_embedding : (B, D*K) the code actually used.
    body_content : (B, T, C) unit-norm body content embeddings.
    generator : decoder intermediates.
    face_content : (B, T, C) E_f of the face content input (training forward only).
    output_face_content : (B, T, C) E_f of the generated face (training forward only).
    output_style : E_s of the generated face (training forward only).
    """

    face: torch.Tensor
    style: StyleOutput | None
    style_embedding: torch.Tensor
    body_content: torch.Tensor
    generator: GeneratorOutput
    face_content: torch.Tensor | None = None
    output_face_content: torch.Tensor | None = None
    output_style: StyleOutput | None = None


#: a body feature's std is at least this fraction of the median std of its kind
STD_FLOOR_FRACTION = 0.05
#: the content feature's layout per joint: [position 3, rot6d 6, velocity 3]
_KIND_OF_COLUMN = (0, 0, 0, 1, 1, 1, 1, 1, 1, 2, 2, 2)


def floored_std(std: torch.Tensor) -> torch.Tensor:
    """``std (D,)`` floored at 1e-3 and at :data:`STD_FLOOR_FRACTION` x the median std of its
    kind (position, rot6d, velocity) when ``D`` is a multiple of 12 joints' features; else of all."""
    std = std.clamp(min=1e-3)
    d = std.shape[0]
    kinds = torch.tensor(_KIND_OF_COLUMN * (d // 12)) if d % 12 == 0 else torch.zeros(d, dtype=torch.long)
    floor = torch.zeros_like(std)
    for k in kinds.unique():
        sel = kinds == k
        floor[sel] = STD_FLOOR_FRACTION * std[sel].median()
    return torch.maximum(std, floor)


class B2F(nn.Module):
    """Body-to-face motion generation with a style reference (one code path for all variants).

    Faces are in the toolkit's internal order everywhere; the importer of the authors' weights
    permutes their ``[jaw, expr]`` rows/columns once (``b2f.official.weights``).
    """

    def __init__(self, cfg: B2FConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.style_encoder = StyleEncoder(cfg)
        self.body_encoder = ContentEncoder(cfg, cfg.body_dim, cfg.body_content_width)
        self.face_encoder = ContentEncoder(cfg, cfg.face_dim, cfg.face_content_width)
        self.generator = Generator(cfg)
        if cfg.normalize_body:
            self.register_buffer("body_mean", torch.zeros(cfg.body_dim))
            self.register_buffer("body_std", torch.ones(cfg.body_dim))

    def set_body_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Store the body-feature normalisation (``(body_dim,)`` each). Each std is floored at
        1e-3 and at :data:`STD_FLOOR_FRACTION` of the median std of its kind of feature (position,
        rotation, velocity of the 144-wide content feature), so a feature nearly constant in the
        training data cannot turn a small change into a huge z."""
        if not self.cfg.normalize_body:
            raise ValueError("this configuration does not normalise body features")
        self.body_mean.copy_(mean)
        self.body_std.copy_(floored_std(std))

    def set_face_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Store the face standardisation (``(face_dim,)`` each; std floored at 1e-4)."""
        if not self.cfg.normalize_face:
            raise ValueError("this configuration does not normalise faces")
        self.generator.face_mean.copy_(mean)
        self.generator.face_std.copy_(std.clamp(min=1e-4))

    def norm_face(self, face: torch.Tensor) -> torch.Tensor:
        """Face in the model's units: standardised with ``normalize_face``, else unchanged."""
        if self.cfg.normalize_face:
            return (face - self.generator.face_mean) / self.generator.face_std
        return face

    def denorm_face(self, face: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`norm_face`."""
        if self.cfg.normalize_face:
            return self.generator.denorm(face)
        return face

    def face_scale(self) -> torch.Tensor | None:
        """The per-coefficient std the reconstruction is measured in (``normalize_face``), or None."""
        return self.generator.face_std if self.cfg.normalize_face else None

    def _norm_body(self, body: torch.Tensor) -> torch.Tensor:
        if self.cfg.normalize_body:
            z = (body - self.body_mean) / self.body_std
            lim = self.cfg.body_z_limit
            return z.clamp(-lim, lim) if lim > 0 else z
        return body

    def encode_body(self, body: torch.Tensor) -> torch.Tensor:
        """E_b: ``(B, T, body_dim)`` -> ``(B, T, C)``."""
        return self.body_encoder(self._norm_body(body))

    def encode_body_last(self, body: torch.Tensor) -> torch.Tensor:
        """E_b of the last frame only, ``(B, 1, C)`` (streaming)."""
        return self.body_encoder.forward_last(self._norm_body(body))

    def encode_face(self, face: torch.Tensor) -> torch.Tensor:
        """E_f: ``(B, T, 53)`` -> ``(B, T, C)``."""
        return self.face_encoder(self.norm_face(face))

    def encode_style(self, style: torch.Tensor, **kwargs) -> StyleOutput:
        """E_s: ``(B, U, 53)`` -> :class:`StyleOutput`; keyword arguments as
        :meth:`StyleEncoder.forward` (``mode``, ``tau``, ``noise``, ``hard``)."""
        return self.style_encoder(self.norm_face(style), **kwargs)

    def _frozen(self, module: nn.Module, *args, **kwargs):
        """Call ``module`` with its parameters detached (gradients reach the inputs only)."""
        state = {k: v.detach() for k, v in module.named_parameters()}
        state.update(dict(module.named_buffers()))
        return functional_call(module, state, args, kwargs)

    def critic_face(self, face: torch.Tensor) -> torch.Tensor:
        """E_f of a generated face for the consistency/cross terms: ``(B, T, 53)`` ->
        ``(B, T, C)``; a fixed critic with ``critic_consistency``, else :meth:`encode_face`."""
        if not self.cfg.critic_consistency:
            return self.encode_face(face)
        return self._frozen(self.face_encoder, self.norm_face(face))

    def critic_style(self, face: torch.Tensor, **kwargs) -> StyleOutput:
        """E_s of a generated face for the consistency/cross terms (see :meth:`critic_face`)."""
        if not self.cfg.critic_consistency:
            return self.encode_style(face, **kwargs)
        return self._frozen(self.style_encoder, self.norm_face(face), **kwargs)

    def forward(self, body: torch.Tensor, style: torch.Tensor | None = None, *,
                face: torch.Tensor | None = None, style_embedding: torch.Tensor | None = None,
                noise: tuple[torch.Tensor | None, torch.Tensor | None] | None = None,
                style_mode: str | None = None) -> B2FOutput:
        """Generate faces.

        Parameters
        ----------
        body : (B, T, body_dim) body content features.
        style : (B, U, 53) style reference (or pass ``style_embedding``).
        face : (B, T, 53) face content; when given, the training-only embeddings are computed.
        style_embedding : (B, D*K) a precomputed style code.
        noise : Gumbel noise ``(for the reference, for the generated face)``, each (B, D, K) or
            None (drawn).
        style_mode : passed to the style encoder ("sample" / "argmax" / None).
        """
        g_ref, g_out = noise if noise is not None else (None, None)
        s_out = None
        if style_embedding is None:
            if style is None:
                raise ValueError("give a style reference or a style embedding")
            s_out = self.encode_style(style, mode=style_mode, noise=g_ref)
            style_embedding = s_out.embedding
        content = self.encode_body(body)
        gen = self.generator(content, style_embedding)
        out = B2FOutput(gen.face, s_out, style_embedding, content, gen)
        if face is not None:
            out.face_content = self.encode_face(face)
            out.output_face_content = self.critic_face(gen.face)
            out.output_style = self.critic_style(gen.face, mode=style_mode, noise=g_out)
        return out

    def generate_last(self, body: torch.Tensor, style_embedding: torch.Tensor) -> torch.Tensor:
        """Face of the window's last frame, ``(B, 1, 53)``; equals ``forward(body,
        style_embedding=e).face[:, -1:]`` (used by streaming)."""
        if self.cfg.decoder_axis == "batch":
            content = self.encode_body_last(body)
        else:
            content = self.encode_body(body)
        return self.generator.forward_last(content, style_embedding)
