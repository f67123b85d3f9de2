"""Streaming generation: each new body frame -> one face frame.

Like the paper's real-time test (§9): the model runs on the previous ``window`` body frames
(50 as in the paper; the authors' runtime used 90) and the last output frame is the current face.
The style code is computed once. Per frame only what the last output depends on is evaluated
(``B2F.generate_last``): the body encoder runs over the window (its attention mixes all frames,
and in the fixed variant positions shift with the window, so nothing can be reused), the final
encoder layer (faithful) and the decoder (both variants) run for the last query only. The
result equals ``model(window).face[-1]`` up to float rounding (tested).

Before ``window`` frames have arrived, the window is whatever has arrived so far.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

from b2f.model import B2F

PAPER_WINDOW = 50
AUTHORS_RUNTIME_WINDOW = 90


class StreamingGenerator:
    """Push body frames ``(body_dim,)``, get face frames ``(53,)``.

    Parameters
    ----------
    model : the network (put in eval mode here).
    style_embedding : ``(D*K,)`` style code, computed once by the caller
        (``FaceGenerator.style_embedding``).
    window : frames of history used per output frame (50 or 90).
    """

    def __init__(self, model: B2F, style_embedding: np.ndarray, window: int = PAPER_WINDOW) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.model = model.eval()
        self.window = window
        self.device = next(model.parameters()).device
        self.style = torch.as_tensor(np.asarray(style_embedding, np.float32), device=self.device)[None]
        self.buffer: deque[torch.Tensor] = deque(maxlen=window)

    def reset(self) -> None:
        self.buffer.clear()

    @torch.inference_mode()
    def push(self, body_frame: np.ndarray) -> np.ndarray:
        """One body feature frame in, the current face frame ``(53,)`` out."""
        frame = torch.as_tensor(np.asarray(body_frame, np.float32), device=self.device)
        if frame.shape != (self.model.cfg.body_dim,):
            raise ValueError(f"body frame must be ({self.model.cfg.body_dim},), got {tuple(frame.shape)}")
        self.buffer.append(frame)
        body = torch.stack(tuple(self.buffer))[None]  # (1, W, Db)
        return self.model.generate_last(body, self.style)[0, 0].cpu().numpy()

    def run(self, body: np.ndarray) -> np.ndarray:
        """Stream a whole body sequence ``(T, body_dim)`` -> faces ``(T, 53)``."""
        return np.stack([self.push(f) for f in np.asarray(body, np.float32)])
