"""Streaming generation: each new body frame -> one face frame.

Like the paper's real-time test (§9): the model runs on the previous ``window`` body frames
(50 as in the paper; the authors' runtime used 90) and the last output frame is the current face.
The style code is computed once. Two paths, chosen by the model:

* **causal models** (``cfg.causal_window > 0``; docs/streaming.md): every attention looks at
  the last ``causal_window`` frames with distance-only biases, so each layer's keys/values of a
  frame are final once computed. :class:`b2f.model.stepper.CausalStepper` keeps them in ring
  buffers and computes only the new frame's row through every layer, in preallocated buffers.
  The output equals the full forward over the whole stream (same banded masks) to float rounding.
  ``backend="onnx"`` runs the same step as one ONNX Runtime call (``b2f.inference.streaming_onnx``).
* **other models**: per frame the body encoder runs over the window (its attention mixes all
  frames, and in the fixed variant positions shift with the window, so nothing can be reused);
  the final encoder layer (faithful) and the decoder run for the last query only
  (``B2F.generate_last``). The result equals ``model(window).face[-1]`` up to float rounding.
  The window lives in a preallocated double ring (no per-frame stacking).

Before ``window`` frames have arrived, the window is whatever has arrived so far.
"""

from __future__ import annotations

import numpy as np
import torch

from b2f.model import B2F
from b2f.model.stepper import CausalStepper

PAPER_WINDOW = 50
AUTHORS_RUNTIME_WINDOW = 90
BACKENDS = ("torch", "onnx")


class StreamingGenerator:
    """Push body frames ``(body_dim,)``, get face frames ``(53,)``.

    Parameters
    ----------
    model : the network (put in eval mode here).
    style_embedding : ``(D*K,)`` style code, computed once by the caller
        (``FaceGenerator.style_embedding``).
    window : frames of history per output frame (50 or 90). Default: 50, or for a causal
        model its ``causal_window`` (another value is refused: the model was trained with it).
    backend : causal models only: ``"torch"`` (:class:`CausalStepper`) or ``"onnx"`` (the same
        step as one ONNX Runtime call, ``b2f.inference.streaming_onnx``; faster on CPU).
    threads : ONNX Runtime intra-op threads of the ``onnx`` backend's session.
    """

    def __init__(self, model: B2F, style_embedding: np.ndarray, window: int | None = None, *,
                 backend: str = "torch", threads: int = 1) -> None:
        cfg = model.cfg
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
        if backend == "onnx" and not cfg.causal_window:
            raise ValueError("the onnx backend needs a causal model (causal_window > 0)")
        if window is None:
            window = cfg.causal_window or PAPER_WINDOW
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        if cfg.causal_window and window != cfg.causal_window:
            raise ValueError(f"window {window} differs from this causal model's causal_window {cfg.causal_window}")
        self.model = model.eval()
        self.window = window
        self.device = next(model.parameters()).device
        code = np.asarray(style_embedding, np.float32)
        if code.shape != (cfg.style_code_dim,):
            raise ValueError(f"style embedding must be ({cfg.style_code_dim},), got {code.shape}")
        self.style = torch.as_tensor(code, device=self.device)[None]
        self.stepper = None
        if backend == "onnx":
            # onnx / onnxruntime: the optional [streaming] extra, imported on use
            from b2f.inference.streaming_onnx import OnnxStepper

            self.stepper = OnnxStepper(model, self.style, threads=threads)
        elif cfg.causal_window:
            self.stepper = CausalStepper(model, self.style)
        # double ring: frame t sits at rows t % W and t % W + W, so the last W frames are always
        # one contiguous slice
        self._ring = torch.zeros(2 * window, cfg.body_dim, device=self.device)
        self.t = 0

    def reset(self) -> None:
        """Forget the stream (the next frame starts a new one)."""
        self.t = 0
        if self.stepper is not None:
            self.stepper.reset()

    def warmup(self, frames: int | None = None) -> None:
        """Run ``frames`` (default ``2 * window``) frames of the mean body, then :meth:`reset`:
        the first real frames then pay no first-call costs."""
        model = self.model
        frame = model.body_mean.cpu().numpy() if model.cfg.normalize_body else np.zeros(model.cfg.body_dim, np.float32)
        for _ in range(2 * self.window if frames is None else frames):
            self.push(frame)
        self.reset()

    @torch.inference_mode()
    def push(self, body_frame: np.ndarray) -> np.ndarray:
        """One body feature frame in, the current face frame ``(53,)`` out."""
        dim = self.model.cfg.body_dim
        frame = np.asarray(body_frame, np.float32)
        if frame.shape != (dim,):
            raise ValueError(f"body frame must be ({dim},), got {frame.shape}")
        if not np.isfinite(frame).all():
            raise ValueError("body frame contains NaN or infinite values")
        x = torch.from_numpy(frame)
        if self.stepper is not None:
            self.t += 1
            y = self.stepper.step(x)
            return (y.numpy() if isinstance(y, torch.Tensor) else y).copy()
        w, p = self.window, self.t % self.window
        self._ring[p].copy_(x)
        self._ring[p + w].copy_(x)
        self.t += 1
        body = self._ring[:self.t] if self.t < w else self._ring[p + 1:p + 1 + w]
        return self.model.generate_last(body[None], self.style)[0, 0].cpu().numpy()

    def run(self, body: np.ndarray) -> np.ndarray:
        """Stream a whole body sequence ``(T, body_dim)`` -> faces ``(T, 53)``."""
        body = np.asarray(body, np.float32)
        if body.ndim != 2:
            raise ValueError(f"body must be (T, {self.model.cfg.body_dim}), got {body.shape}")
        return np.stack([self.push(f) for f in body]) if len(body) else np.zeros((0, self.model.cfg.face_dim), np.float32)
