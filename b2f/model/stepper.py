"""Exact per-frame step of a causal B2F model (``cfg.causal_window > 0``).

Every attention of such a model (body encoder, decoder self- and cross-attention) looks at the
last ``W = causal_window`` frames with a bias that depends only on the frame distance, so a
frame's keys and values never change once computed. :class:`CausalStepper` keeps them in one
ring buffer of ``W`` slots per attention layer and, per new body frame, computes only that
frame's row through every layer: no recomputation, and all buffers are allocated once.

The result equals ``model(body[:t + 1], style_embedding=e).face[0, t]`` (the full forward over
the whole stream with the same banded causal masks) up to float rounding (tested to 1e-5).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from b2f.model.layers import alibi_slopes
from b2f.model.network import B2F


class _Attn:
    """One attention layer's weights, its ring cache and its preallocated buffers and views.

    Self-attention: ``w_in`` packs the query, key and value rows (``w_kv`` is None); cross-
    attention: ``w_in`` is the query's, ``w_kv`` the keys'/values' (of another input). The ring
    ``cache`` is ``(2, H, W, hd)`` (keys, values); slot j holds the frame with ``t % W == j``.
    """

    def __init__(self, w_in: torch.Tensor, b_in: torch.Tensor, w_kv: torch.Tensor | None,
                 b_kv: torch.Tensor | None, w_o: torch.Tensor, b_o: torch.Tensor, heads: int, window: int) -> None:
        e = w_o.shape[0]
        hd = e // heads
        self.w_in, self.b_in, self.w_kv, self.b_kv, self.w_o, self.b_o = w_in, b_in, w_kv, b_kv, w_o, b_o
        self.cache = torch.zeros(2, heads, window, hd)
        self.keys_t = self.cache[0].transpose(1, 2)  # (H, hd, W)
        self.values = self.cache[1]  # (H, W, hd)
        self.slots = [self.cache[:, :, j] for j in range(window)]  # each (2, H, hd)
        self.proj = torch.empty(w_in.shape[0])  # (3E,) self / (E,) cross
        if w_kv is None:
            self.kv = None
            self.q = self.proj[:e].view(heads, 1, hd)
            self.new_kv = self.proj[e:].view(2, heads, hd)
        else:
            self.kv = torch.empty(2 * e)
            self.q = self.proj.view(heads, 1, hd)
            self.new_kv = self.kv.view(2, heads, hd)
        self.scale = 1.0 / math.sqrt(hd)
        self.scores = torch.empty(heads, 1, window)
        self.probs = torch.empty(heads, 1, window)
        self.mixed = torch.empty(heads, 1, hd)
        self.mixed_flat = self.mixed.view(-1)
        self.out = torch.empty(e)

    def __call__(self, q_in: torch.Tensor, kv_in: torch.Tensor | None, bias: torch.Tensor, slot: int) -> torch.Tensor:
        """Write this frame's key/value into ``slot``, attend from its query: ``(E,)``.

        ``kv_in`` None = self-attention (the packed projection of ``q_in`` gives q, k, v).
        """
        torch.addmv(self.b_in, self.w_in, q_in, out=self.proj)
        if kv_in is not None:
            torch.addmv(self.b_kv, self.w_kv, kv_in, out=self.kv)
        self.slots[slot].copy_(self.new_kv)
        torch.baddbmm(bias, self.q, self.keys_t, alpha=self.scale, out=self.scores)
        torch.softmax(self.scores, -1, out=self.probs)
        torch.bmm(self.probs, self.values, out=self.mixed)  # (H, 1, hd)
        return torch.addmv(self.b_o, self.w_o, self.mixed_flat, out=self.out)

    def reset(self) -> None:
        self.cache.zero_()


def _fold(w: torch.Tensor, b: torch.Tensor, w_in: torch.Tensor | None = None, b_in: torch.Tensor | None = None,
          const: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The affine map ``x -> W y + b`` rewritten as one map of ``x`` (float64 products).

    ``y = W_in x + b_in`` (two maps composed), ``y = [const, x]`` (a constant leading part
    folded into the bias) or ``y = x`` (the weights as they are).
    """
    w64, b64 = w.double(), b.double()
    if const is not None:
        n = const.shape[0]
        return w[:, n:].contiguous(), (w64[:, :n] @ const.double() + b64).float()
    if w_in is None:
        return w.contiguous(), b.contiguous()
    return (w64 @ w_in.double()).float(), (w64 @ b_in.double() + b64).float()


def _attn(mha: nn.MultiheadAttention, window: int, *, cross: bool = False,
          kv_map: tuple[torch.Tensor, torch.Tensor] | None = None,
          style: torch.Tensor | None = None) -> _Attn:
    """Split ``mha``'s packed projection into the stepper's layout.

    ``kv_map = (W, b)``: a linear map applied to the key/value input first (the decoder's memory
    projection), folded into the key/value weights. ``style``: the constant leading part of the
    input (the decoder's projected style code), folded into the biases.
    """
    e, h = mha.embed_dim, mha.num_heads
    w, b = mha.in_proj_weight.detach(), mha.in_proj_bias.detach()
    if cross:
        w_in, b_in = _fold(w[:e], b[:e])
        w_kv, b_kv = _fold(w[e:], b[e:], *(kv_map or (None, None)))
    else:
        w_in, b_in = _fold(w, b, const=style)
        w_kv = b_kv = None
    return _Attn(w_in, b_in, w_kv, b_kv, mha.out_proj.weight.detach().contiguous(),
                 mha.out_proj.bias.detach().contiguous(), h, window)


def _ring_bias(slopes_times_age: torch.Tensor, window: int) -> list[list[torch.Tensor]]:
    """Per-slot biases ``[filled, warm-up][s]``, each ``(H, 1, W)``, for the frame in slot s.

    ``slopes_times_age[h, a]`` is the bias of a key ``a`` frames back; a slot not yet written
    (warm-up, slot > s) gets ``-inf``.
    """
    s = torch.arange(window)[:, None]
    j = torch.arange(window)[None, :]
    age = (s - j) % window  # (W, W): age of slot j when the newest frame sits in slot s
    full = slopes_times_age[:, age].permute(1, 0, 2)[:, :, None, :]  # (W, H, 1, W)
    warm = full.masked_fill((j > s)[:, None, None, :], float("-inf"))
    return [[b.contiguous() for b in table] for table in (full, warm)]


class CausalStepper:
    """One body frame in, one face frame out, exactly as the causal model's full forward.

    Parameters
    ----------
    model : a :class:`B2F` with ``cfg.causal_window > 0`` (its weights are read, not copied:
        build a new stepper after changing them).
    style_embedding : (D*K,) or (1, D*K) style code.
    """

    def __init__(self, model: B2F, style_embedding: torch.Tensor) -> None:
        cfg = model.cfg
        if not cfg.causal_window:
            raise ValueError("CausalStepper needs a causal model (cfg.causal_window > 0)")
        if next(model.parameters()).device.type != "cpu":
            raise ValueError("CausalStepper runs on the CPU")
        model.eval()
        self.cfg, self.window = cfg, cfg.causal_window
        style = torch.as_tensor(style_embedding, dtype=torch.float32).reshape(-1)
        if style.shape != (cfg.style_code_dim,):
            raise ValueError(f"style embedding must be ({cfg.style_code_dim},), got {tuple(style.shape)}")
        with torch.no_grad():
            self._build(model, style)
        self.reset()

    def _build(self, model: B2F, style: torch.Tensor) -> None:
        cfg, w = self.cfg, self.window
        enc, gen = model.body_encoder, model.generator
        self.body_mean = model.body_mean.clone() if cfg.normalize_body else torch.zeros(cfg.body_dim)
        self.body_std = model.body_std.clone() if cfg.normalize_body else torch.ones(cfg.body_dim)
        self.z_limit = float(cfg.body_z_limit) if cfg.normalize_body else 0.0
        self.in_proj = None if enc.in_proj is None else (enc.in_proj.weight.detach(), enc.in_proj.bias.detach())
        self.enc_layers = list(enc.encoder.layers)
        if any(layer.norm_first for layer in (*self.enc_layers, *gen.decoder.layers)):
            raise ValueError("CausalStepper expects post-norm layers")
        self.enc_attn = [_attn(layer.self_attn, w) for layer in self.enc_layers]
        self.out_proj = (enc.out_proj.weight.detach(), enc.out_proj.bias.detach())
        ages = torch.arange(w, dtype=torch.float32)
        self.enc_bias = _ring_bias(-alibi_slopes(cfg.content_heads)[:, None] * ages, w)
        self.dec_layers = list(gen.decoder.layers)
        s = gen.style_proj(style[None])[0]  # (S,) projected style code, constant over the stream
        self.style = s
        # layer 0's self-attention input is [style, content]: the style part is folded into its biases
        self.dec_self = [_attn(layer.self_attn, w, style=s if i == 0 else None) for i, layer in enumerate(self.dec_layers)]
        mem = (gen.memory_proj.weight, gen.memory_proj.bias)
        self.dec_cross = [_attn(layer.multihead_attn, w, cross=True, kv_map=mem) for layer in self.dec_layers]
        steps = torch.div(ages, cfg.bias_period, rounding_mode="floor")
        self.dec_bias = _ring_bias(-alibi_slopes(cfg.decoder_heads)[:, None] * steps, w)
        self.cross_bias = _ring_bias(torch.zeros(cfg.decoder_heads, w), w)
        rest = gen.rest_offset(style[None])  # F20: the resting face is constant over the stream
        bias = gen.head.bias.detach() if rest is None else gen.head.bias.detach() + rest.reshape(-1)
        self.head = (gen.head.weight.detach(), bias.contiguous())
        if cfg.normalize_face:
            self.face_mean, self.face_std = gen.face_mean.clone(), gen.face_std.clone()
        else:
            self.face_mean, self.face_std = torch.zeros(cfg.face_dim), torch.ones(cfg.face_dim)
        # preallocated per-frame buffers
        width = enc.out_proj.in_features
        self.x = torch.empty(cfg.body_dim)
        self.h_in = torch.empty(width)
        self.ff_enc = torch.empty(cfg.content_ff)
        self.ff_enc2 = torch.empty(cfg.content_ff)
        self.res_enc = torch.empty(width)
        self.content = torch.empty(cfg.content_dim)
        self.tgt = torch.cat([s, torch.zeros(cfg.content_dim)])  # (decoder_dim,) [style, content]
        self.ff_dec = torch.empty(cfg.decoder_ff)
        self.res_dec = torch.empty(cfg.decoder_dim)
        self.face = torch.empty(cfg.face_dim)
        # 0-dim float32 constants: Python scalars would be converted on every call
        self._inv_sqrt2, self._one, self._half = (torch.tensor(v) for v in (0.7071067811865476, 1.0, 0.5))

    def reset(self) -> None:
        """Forget the stream (the next frame is frame 0)."""
        self.t = 0
        for a in (*self.enc_attn, *self.dec_self, *self.dec_cross):
            a.reset()

    @staticmethod
    def _norm(x: torch.Tensor, norm: nn.LayerNorm) -> torch.Tensor:
        return F.layer_norm(x, norm.normalized_shape, norm.weight, norm.bias, norm.eps)

    @torch.inference_mode()
    def step(self, frame: torch.Tensor) -> torch.Tensor:
        """Body feature frame ``(body_dim,)`` -> face frame ``(53,)`` (internal order).

        The returned tensor is a buffer overwritten by the next step: copy it to keep it.
        """
        slot = self.t % self.window
        warm = int(self.t < self.window)
        torch.sub(frame, self.body_mean, out=self.x).div_(self.body_std)
        if self.z_limit > 0:
            self.x.clamp_(-self.z_limit, self.z_limit)
        h = self.x if self.in_proj is None else torch.addmv(self.in_proj[1], self.in_proj[0], self.x, out=self.h_in)
        bias = self.enc_bias[warm][slot]
        for layer, a in zip(self.enc_layers, self.enc_attn, strict=True):
            h = self._norm(torch.add(h, a(h, None, bias, slot), out=self.res_enc), layer.norm1)
            f = torch.addmv(layer.linear1.bias, layer.linear1.weight, h, out=self.ff_enc)
            # exact GELU, 0.5 x (1 + erf(x / sqrt 2)): F.gelu costs ~10x more on short vectors
            g = torch.mul(f, self._inv_sqrt2, out=self.ff_enc2).erf_().add_(self._one).mul_(f).mul_(self._half)
            f = torch.addmv(layer.linear2.bias, layer.linear2.weight, g, out=self.res_enc).add_(h)
            h = self._norm(f, layer.norm2)
        c = torch.addmv(self.out_proj[1], self.out_proj[0], h, out=self.content)
        c.div_(c.norm().clamp_min(1e-12))  # F.normalize
        self.tgt[-c.shape[0]:].copy_(c)
        x, sb, cb = self.tgt, self.dec_bias[warm][slot], self.cross_bias[warm][slot]
        for i, (layer, sa, ca) in enumerate(zip(self.dec_layers, self.dec_self, self.dec_cross, strict=True)):
            y = sa(c if i == 0 else x, None, sb, slot)
            x = self._norm(torch.add(x, y, out=self.res_dec), layer.norm1)
            x = self._norm(torch.add(x, ca(x, c, cb, slot), out=self.res_dec), layer.norm2)
            f = torch.addmv(layer.linear1.bias, layer.linear1.weight, x, out=self.ff_dec).relu_()
            x = self._norm(torch.addmv(layer.linear2.bias, layer.linear2.weight, f, out=self.res_dec).add_(x),
                           layer.norm3)
        self.t += 1
        return torch.addmv(self.head[1], self.head[0], x, out=self.face).mul_(self.face_std).add_(self.face_mean)
