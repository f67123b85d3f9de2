"""Offline generation for sequences of any length, and the high-level :class:`FaceGenerator`.

Windowing: a sequence longer than ``window`` frames is cut into windows of ``window`` frames
starting every ``window - overlap`` frames (the last one aligned to the end). Each window is
generated independently with the same style code, and overlapping outputs are cross-faded with
linear ramps (weight rising over a window's first ``overlap`` frames and falling over its last
``overlap`` frames, the sequence's own ends excepted). Memory is bounded by ``window`` and
``chunk`` (windows per forward), not by the sequence length, and the model only ever sees window
lengths like its training crops (60-90 frames) — positions beyond those are never used.
Defaults: window 90, overlap 30. ``window=0`` runs one forward over the whole sequence, as the
authors' CLI does (quadratic memory in T).

A causal model (``causal_window`` W > 0) is generated exactly instead: a frame's face
depends only on the last ``(content_layers + decoder_layers) * (W - 1)`` body frames (its
receptive field), so the sequence is run in chunks of ``CAUSAL_CHUNK`` output frames, each
preceded by that many frames of context whose outputs are dropped; the result equals one
forward over the whole sequence and the stream (``b2f.inference.streaming``), with bounded memory.
(With per-frame style codes a causal model is windowed like the others.)

The ``faithful`` variant's decoder mixes the samples of a batch (the authors' bug), so its
windows are always run one at a time (B=1, where it is exact).

Style codes are deterministic by default: one-hot argmax per group (the paper's optional hard
sampling). ``style_mode="sample"`` reproduces the authors' random draw at tau = 1e-6.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from b2f.inference.ood import OODReport, ood_report
from b2f.model import B2F
from b2f.model.checkpoint import model_from_checkpoint
from b2f.model.embedded import resolve_b2f_checkpoint
from b2f.motion.features import model_body
from contracts.files import sha256_file

if TYPE_CHECKING:
    from b2f.motion.motionx import MotionXClip

log = logging.getLogger(__name__)

DEFAULT_WINDOW = 90
DEFAULT_OVERLAP = 30
#: output frames per forward of the exact causal path (plus the receptive field as context)
CAUSAL_CHUNK = 512
#: the embedded default checkpoint (tiny preset trained on ``b2f synth`` data)
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "data" / "default_b2f.pt"


def window_starts(n: int, window: int, overlap: int) -> list[int]:
    """Start frames of the windows covering ``n`` frames (the last window ends at ``n``)."""
    if window <= 0 or n <= window:
        return [0]
    if not 0 <= overlap < window:
        raise ValueError(f"overlap must be in [0, window), got {overlap} for window {window}")
    hop = window - overlap
    starts = list(range(0, n - window + 1, hop))
    if starts[-1] + window < n:
        starts.append(n - window)
    return starts


def blend_weights(length: int, overlap: int, first: bool, last: bool) -> np.ndarray:
    """Cross-fade weights ``(length,)``: linear ramps of ``overlap`` frames at inner ends."""
    w = np.ones(length, dtype=np.float64)
    ramp = np.arange(1, overlap + 1, dtype=np.float64) / (overlap + 1)
    if overlap and not first:
        w[:overlap] = ramp
    if overlap and not last:
        w[length - overlap:] = ramp[::-1]
    return w


def _as_tensor(x, device) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float32), device=device)


@torch.inference_mode()
def encode_style(model: B2F, style_face: np.ndarray, mode: str = "argmax") -> np.ndarray:
    """Style code of a reference ``(U, 53)`` -> ``(D*K,)``."""
    style_face = np.asarray(style_face, dtype=np.float32)
    if style_face.ndim != 2 or style_face.shape[1] != model.cfg.face_dim:
        raise ValueError(f"style reference must be (U, {model.cfg.face_dim}), got {style_face.shape}")
    device = next(model.parameters()).device
    s = model.eval().encode_style(_as_tensor(style_face, device)[None], mode=mode)
    return s.embedding[0].cpu().numpy()


@torch.inference_mode()
def generate_sequence(model: B2F, body: np.ndarray, style_embedding: np.ndarray,
                      window: int = DEFAULT_WINDOW, overlap: int = DEFAULT_OVERLAP,
                      chunk: int = 32) -> np.ndarray:
    """Face ``(T, 53)`` for a body ``(T, body_dim)`` and a style code ``(D*K,)`` (see module doc).

    ``style_embedding`` may also be ``(T, D*K)``: one code per frame (style transitions); each
    window then uses the mean code of its frames.
    """
    model.eval()
    body = np.asarray(body, dtype=np.float32)
    cfg = model.cfg
    if body.ndim != 2 or body.shape[1] != cfg.body_dim:
        raise ValueError(f"body must be (T, {cfg.body_dim}), got {body.shape}")
    n = body.shape[0]
    if n == 0:
        return np.zeros((0, cfg.face_dim), np.float32)
    emb = np.asarray(style_embedding, dtype=np.float32)
    per_frame = emb.ndim == 2
    if emb.shape[-1] != cfg.style_code_dim or (per_frame and emb.shape[0] != n):
        raise ValueError(f"style embedding must be ({cfg.style_code_dim},) or ({n}, {cfg.style_code_dim}), got {emb.shape}")
    device = next(model.parameters()).device
    if cfg.causal_window and not per_frame:
        return _generate_causal(model, body, emb, device)
    win = n if window <= 0 else min(window, n)
    starts = window_starts(n, win, overlap)
    acc = np.zeros((n, cfg.face_dim), np.float64)
    wsum = np.zeros(n, np.float64)
    step = 1 if cfg.decoder_axis == "batch" else max(1, chunk)
    for c in range(0, len(starts), step):
        group = starts[c:c + step]
        b = _as_tensor(np.stack([body[s:s + win] for s in group]), device)  # (G, W, Db)
        codes = np.stack([emb[s:s + win].mean(0) if per_frame else emb for s in group])
        y = model(b, style_embedding=_as_tensor(codes, device)).face.cpu().numpy()  # (G, W, 53)
        for k, s in enumerate(group):
            w = blend_weights(win, overlap if len(starts) > 1 else 0, s == 0, s + win >= n)
            acc[s:s + win] += w[:, None] * y[k]
            wsum[s:s + win] += w
    return (acc / wsum[:, None]).astype(np.float32)


def receptive_field(cfg) -> int:  # noqa: ANN001 - B2FConfig
    """Body frames before frame t that a causal model's face at t depends on."""
    return (cfg.content_layers + cfg.decoder_layers) * (cfg.causal_window - 1)


@torch.inference_mode()
def _generate_causal(model: B2F, body: np.ndarray, emb: np.ndarray, device: torch.device,
                     chunk: int = CAUSAL_CHUNK, context: int | None = None) -> np.ndarray:
    """Exact whole-sequence faces of a causal model: chunks with their receptive field (or
    ``context`` frames) as context."""
    n = body.shape[0]
    ctx = receptive_field(model.cfg) if context is None else context
    code = _as_tensor(emb[None], device)
    out = np.empty((n, model.cfg.face_dim), np.float32)
    for s in range(0, n, chunk):
        lo, hi = max(0, s - ctx), min(n, s + chunk)
        y = model(_as_tensor(body[None, lo:hi], device), style_embedding=code).face[0]
        out[s:hi] = y[s - lo:].cpu().numpy()
    return out


class FaceGenerator:
    """What the stimulus builder, ``b2f generate``, ``b2f evaluate`` and the demo call::

        gen = FaceGenerator.from_checkpoint(None)          # the embedded default
        body = gen.body_input(clip)                        # (T, 144), or (T, 66) for smpl_pose
        face = gen.generate(body, style_face_or_code)      # (T, 53) internal order
        code = gen.style_embedding(style_face)             # (D*K,)
    """

    def __init__(self, model: B2F, payload: dict | None = None, sha256: str = "",
                 window: int = DEFAULT_WINDOW, overlap: int = DEFAULT_OVERLAP) -> None:
        self.model = model.eval()
        self.payload = payload or {}
        self.sha256 = sha256
        self.window, self.overlap = window, overlap

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None, device: str = "cpu") -> FaceGenerator:
        """Load a ``kind="b2f"`` checkpoint (``None`` or ``"default"`` = :data:`DEFAULT_CHECKPOINT`;
        other shipped names: :data:`b2f.model.embedded.EMBEDDED_B2F`)."""
        path = resolve_b2f_checkpoint(path)
        model, payload = model_from_checkpoint(path, device)
        return cls(model, payload, sha256_file(path))

    @property
    def config(self):
        return self.model.cfg

    @property
    def variant(self) -> str:
        return self.model.cfg.variant

    @property
    def body_kind(self) -> str:
        """The body input the checkpoint was trained on: ``"features"`` (the 144-dim content
        feature) or ``"smpl_pose"`` (the Table 1 ablation's raw SMPL-X axis-angles)."""
        return str(self.payload.get("extra", {}).get("body_kind", "features"))

    def body_input(self, clip: MotionXClip) -> np.ndarray:
        """The model's body input for a Motion-X clip, honouring :attr:`body_kind`: ``(T, body_dim)``."""
        return model_body(clip, self.body_kind)

    def body_statistics(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The checkpoint's training body statistics ``(mean, std)`` ``(body_dim,)`` (the model's
        own normalisation, else the checkpoint's ``extra``), or None when it has none."""
        m = self.model
        if m.cfg.normalize_body:
            return m.body_mean.detach().cpu().numpy(), m.body_std.detach().cpu().numpy()
        extra = self.payload.get("extra", {})
        if "body_mean" in extra and "body_std" in extra:
            return np.asarray(extra["body_mean"], np.float32), np.asarray(extra["body_std"], np.float32)
        return None

    def ood(self, body: np.ndarray) -> OODReport | None:
        """How far the body input ``(T, body_dim)`` lies outside the training bodies
        (:mod:`b2f.inference.ood`), or None when the checkpoint carries no statistics."""
        stats = self.body_statistics()
        return None if stats is None else ood_report(body, *stats)

    def style_embedding(self, style_face: np.ndarray, mode: str = "argmax") -> np.ndarray:
        """Style code ``(D*K,)`` of a reference face sequence ``(U, 53)``."""
        return encode_style(self.model, style_face, mode)

    def _code(self, style: np.ndarray) -> np.ndarray:
        style = np.asarray(style, dtype=np.float32)
        if style.ndim == 1 or (style.ndim == 2 and style.shape[1] == self.config.style_code_dim
                               and self.config.style_code_dim != self.config.face_dim):
            return style
        return self.style_embedding(style)

    def generate(self, body: np.ndarray, style: np.ndarray) -> np.ndarray:
        """Face ``(T, 53)`` for the body input ``(T, body_dim)`` (:meth:`body_input`); ``style`` is a reference face
        ``(U, 53)``, a code ``(D*K,)`` or per-frame codes ``(T, D*K)``."""
        return generate_sequence(self.model, body, self._code(style), self.window, self.overlap)
