"""Body-face coupling: how strongly a face's action signals follow the body's motion signals at
short lags, and the distribution of that number under random pairings of bodies and faces
(``docs/audit.md``).

``coupling(body, face)`` is, for each face signal, the strongest Pearson r (signed) with any body
signal at a lag from 0 to ``MAX_LAG_S`` with the face *after* the body; the mean of those over the
face signals that move. A face made for this body scores high, a face made for another body (a
derangement) scores like the random-pairing null, a static face scores 0.

Causal and signed on purpose: a face reacts to the body after it, and its action signals are
activations that rise with the body's activity. Measured on fresh synthetic worlds (40 clips,
3-s excerpts, the shipped model's faces), the share of bodies whose own face out-scores a
deranged one was 0.75-0.82 with this definition and 0.55-0.72 with the strongest |r| over
lags of either sign, which a pair of smooth 3-s signals reaches by chance (``docs/audit.md``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from contracts.face import FPS

#: lags searched, seconds: the face 0 .. MAX_LAG_S after the body
MAX_LAG_S = 0.5
#: a signal whose std is below this does not move (it is left out; a face with none scores 0)
STILL_STD = 1e-6
#: fewest overlapping frames a lag needs
MIN_OVERLAP = 8


def _matrix(signals: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    return np.stack([np.asarray(v, dtype=np.float64)[:n] for v in signals.values()])  # (K, n)


def _z(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows standardised, and which rows move."""
    sd = x.std(axis=1, keepdims=True)
    moving = sd[:, 0] > STILL_STD
    return (x - x.mean(axis=1, keepdims=True)) / np.where(sd > STILL_STD, sd, 1.0), moving


def correlation_by_lag(body: np.ndarray, face: np.ndarray, max_lag: int) -> np.ndarray:
    """``(L+1, Kb, Kf)`` Pearson r of body ``(Kb, T)`` and face ``(Kf, T)`` rows with the face
    ``0..L`` frames after the body (overlap only; 0 where a row is constant over the overlap)."""
    n = min(body.shape[1], face.shape[1])
    out = np.zeros((max_lag + 1, body.shape[0], face.shape[0]))
    for lag in range(max_lag + 1):
        b, f = body[:, : n - lag], face[:, lag:n]
        if b.shape[1] < MIN_OVERLAP:
            continue
        zb, mb = _z(b)
        zf, mf = _z(f)
        out[lag] = (zb @ zf.T) / b.shape[1] * mb[:, None] * mf[None, :]
    return out


def coupling(body: Mapping[str, np.ndarray], face: Mapping[str, np.ndarray],
             max_lag_s: float = MAX_LAG_S) -> float:
    """Body-face coupling in [-1, 1] (module docstring); 0 for a face that does not move."""
    n = min(len(next(iter(body.values()))), len(next(iter(face.values()))))
    fb, ff = _matrix(body, n), _matrix(face, n)
    moving = ff.std(axis=1) > STILL_STD
    if not moving.any():
        return 0.0
    r = correlation_by_lag(fb, ff[moving], int(round(max_lag_s * FPS)))
    return float(r.max(axis=(0, 1)).mean())


def null_distribution(bodies: Mapping[str, Mapping[str, np.ndarray]],
                      faces: Mapping[str, Mapping[str, np.ndarray]], *, max_pairs: int = 300,
                      seed: int = 0, max_lag_s: float = MAX_LAG_S) -> np.ndarray:
    """Coupling of random pairings: each body with the faces generated from *other* clips.

    Parameters
    ----------
    bodies : clip -> body signals; faces : clip -> face signals (the face generated from that clip).
    max_pairs : at most this many (body, face) pairings, drawn at random when there are more.

    Returns
    -------
    ``(K,)`` couplings (empty when fewer than two clips have both).
    """
    clips = sorted(set(bodies) & set(faces))
    pairs = [(b, f) for b in clips for f in clips if b != f]
    if len(pairs) > max_pairs:
        rng = np.random.default_rng(seed)
        pairs = [pairs[i] for i in sorted(rng.choice(len(pairs), max_pairs, replace=False))]
    return np.asarray([coupling(bodies[b], faces[f], max_lag_s) for b, f in pairs], dtype=np.float64)


def percentile_in(value: float, null: Sequence[float]) -> float:
    """Share (0..100) of the null distribution below ``value`` (NaN for an empty null)."""
    null = np.asarray(null, dtype=np.float64)
    return float(100 * (null < value).mean()) if null.size else float("nan")
