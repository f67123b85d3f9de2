"""Resampling motion in time: quaternion SLERP for rotations, linear for translations."""

from __future__ import annotations

import numpy as np

#: relative frame-rate difference below which no resampling is done (BVH writes ``Frame Time`` with
#: 7 decimals, so a 30 fps file reads as 30.00003 fps)
SAME_RATE_TOL = 1e-4


def output_times(n_frames: int, src_fps: float, fps: float, start: float | None = None, end: float | None = None) -> np.ndarray:
    """Times (seconds from the first source frame) of the output frames.

    ``start``/``end`` (seconds, inclusive) cut the source; the result is ``start + k / fps``.
    """
    duration = (n_frames - 1) / src_fps
    t0 = 0.0 if start is None else float(start)
    t1 = duration if end is None else min(float(end), duration)
    if t0 < 0 or t0 > duration:
        raise ValueError(f"--start {t0:g} s lies outside the motion (0 .. {duration:.3f} s)")
    if t1 < t0:
        raise ValueError(f"--end {t1:g} s is before --start {t0:g} s")
    n = int(np.floor((t1 - t0) * fps + 1e-6)) + 1
    return t0 + np.arange(n) / fps


def _bracket(times: np.ndarray, n_frames: int, src_fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = times * src_fps
    i0 = np.clip(np.floor(x + 1e-9).astype(np.int64), 0, n_frames - 1)
    i1 = np.minimum(i0 + 1, n_frames - 1)
    frac = np.clip(x - i0, 0.0, 1.0)
    frac[i0 == i1] = 0.0
    return i0, i1, frac


def slerp(q: np.ndarray, times: np.ndarray, src_fps: float) -> np.ndarray:
    """Resample unit quaternions ``q (N, ..., 4)`` at ``times`` -> ``(len(times), ..., 4)``.

    Shortest-path SLERP between the bracketing frames; a time on a source frame returns that
    frame's quaternion exactly.
    """
    i0, i1, frac = _bracket(times, q.shape[0], src_fps)
    a, b = q[i0], q[i1]  # (M, ..., 4)
    dot = (a * b).sum(-1, keepdims=True)
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot).clip(max=1.0)
    f = frac.reshape((-1,) + (1,) * (q.ndim - 1))
    theta = np.arccos(dot)
    sin = np.sin(theta)
    near = sin < 1e-6
    wa = np.where(near, 1.0 - f, np.sin((1.0 - f) * theta) / np.where(near, 1.0, sin))
    wb = np.where(near, f, np.sin(f * theta) / np.where(near, 1.0, sin))
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def lerp(x: np.ndarray, times: np.ndarray, src_fps: float) -> np.ndarray:
    """Linear resampling of ``x (N, ...)`` at ``times`` -> ``(len(times), ...)``."""
    i0, i1, frac = _bracket(times, x.shape[0], src_fps)
    f = frac.reshape((-1,) + (1,) * (x.ndim - 1))
    return (1.0 - f) * x[i0] + f * x[i1]


def same_rate(src_fps: float, fps: float) -> bool:
    return abs(src_fps - fps) <= SAME_RATE_TOL * fps
