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
    """Fit on whole clips (each clip's own face is its style reference, as in training).

    The normal equations are accumulated clip by clip (memory ``O(n_in^2)``, not ``O(frames x n_in)``,
    so the anchor fits on thousands of captured clips).
    """
    if not bodies:
        raise ValueError("fit_ridge needs at least one clip")
    n = sum(len(b) for b in bodies)
    mean = sum(np.asarray(b, np.float64).sum(0) for b in bodies) / n
    var = sum(((np.asarray(b, np.float64) - mean) ** 2).sum(0) for b in bodies) / n
    anchor = RidgeAnchor(mean, np.maximum(np.sqrt(var), 1e-3), np.zeros(1), np.zeros(1),
                         np.zeros(1), half, stride, lam)
    n_in, n_out = anchor.design(bodies[0][:1], faces[0]).shape[1], np.shape(faces[0])[1]
    sx, sy = np.zeros(n_in), np.zeros(n_out)
    sxx, sxy = np.zeros((n_in, n_in)), np.zeros((n_in, n_out))
    for b, f in zip(bodies, faces, strict=True):
        x, y = anchor.design(b, f), np.asarray(f, np.float64)
        sx += x.sum(0)
        sy += y.sum(0)
        sxx += x.T @ x
        sxy += x.T @ y
    anchor.x_mean, anchor.y_mean = sx / n, sy / n
    gram = sxx - n * np.outer(anchor.x_mean, anchor.x_mean) + lam * np.eye(n_in)
    anchor.coef = np.linalg.solve(gram, sxy - n * np.outer(anchor.x_mean, anchor.y_mean))
    return anchor
