"""A linear anchor for every evaluation: ridge regression from a body-feature window and the
style reference's mean expression to the 50 expression coefficients.

Input per frame t: the (normalised) body features at frames ``t + k`` for
``k in range(-half, half + 1, stride)`` (edge frames repeated at the clip ends), concatenated with
the style reference's mean expression; output: the frame's 50 expression coefficients; the jaw is
predicted the same way. Fit in closed form (``(X'X + lam I)^-1 X'Y`` on centred data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contracts.face import EXPR_DIM

DEFAULT_HALF = 12
DEFAULT_STRIDE = 3
DEFAULT_LAMBDA = 10.0


def window_features(body: np.ndarray, half: int = DEFAULT_HALF, stride: int = DEFAULT_STRIDE) -> np.ndarray:
    """Stack the lagged body frames: ``(T, Db)`` -> ``(T, n_lags * Db)``."""
    n = len(body)
    idx = np.arange(n)[:, None] + np.arange(-half, half + 1, stride)[None]
    return body[np.clip(idx, 0, n - 1)].reshape(n, -1)


@dataclass
class RidgeAnchor:
    """Fitted ridge map (see module doc)."""

    body_mean: np.ndarray
    body_std: np.ndarray
    x_mean: np.ndarray
    y_mean: np.ndarray
    coef: np.ndarray  # (n_in, 53)
    half: int = DEFAULT_HALF
    stride: int = DEFAULT_STRIDE
    lam: float = DEFAULT_LAMBDA

    def design(self, body: np.ndarray, style_face: np.ndarray) -> np.ndarray:
        """Design matrix ``(T, n_in)`` of one clip."""
        b = (np.asarray(body, np.float64) - self.body_mean) / self.body_std
        s = np.asarray(style_face, np.float64)[:, :EXPR_DIM].mean(0)
        return np.concatenate([window_features(b, self.half, self.stride),
                               np.repeat(s[None], len(b), axis=0)], axis=1)

    def predict(self, body: np.ndarray, style_face: np.ndarray) -> np.ndarray:
        """Face ``(T, 53)`` for a body ``(T, Db)`` and a style reference ``(U, 53)``."""
        x = self.design(body, style_face) - self.x_mean
        return (x @ self.coef + self.y_mean).astype(np.float32)


def fit_ridge(bodies: list[np.ndarray], faces: list[np.ndarray], lam: float = DEFAULT_LAMBDA,
              half: int = DEFAULT_HALF, stride: int = DEFAULT_STRIDE) -> RidgeAnchor:
    """Fit on whole clips (each clip's own face is its style reference, as in training)."""
    if not bodies:
        raise ValueError("fit_ridge needs at least one clip")
    flat = np.concatenate(bodies).astype(np.float64)
    anchor = RidgeAnchor(flat.mean(0), np.maximum(flat.std(0), 1e-3), np.zeros(1), np.zeros(1),
                         np.zeros(1), half, stride, lam)
    x = np.concatenate([anchor.design(b, f) for b, f in zip(bodies, faces, strict=True)])
    y = np.concatenate(faces).astype(np.float64)
    anchor.x_mean, anchor.y_mean = x.mean(0), y.mean(0)
    xc, yc = x - anchor.x_mean, y - anchor.y_mean
    gram = xc.T @ xc + lam * np.eye(xc.shape[1])
    anchor.coef = np.linalg.solve(gram, xc.T @ yc)
    return anchor
