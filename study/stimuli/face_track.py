"""Fitting a face track to a body's length: the builder gives the renderer the fitted track, and
the stimulus audit measures the same one."""

from __future__ import annotations

import numpy as np


def fit_face_length(track: np.ndarray, n: int) -> np.ndarray:
    """Cut or loop (ping-pong, so without a jump) a ``(T, C)`` face track to ``n`` frames."""
    if track.shape[0] >= n:
        return track[:n]
    cycle = np.concatenate([track, track[::-1][1:-1]]) if track.shape[0] > 2 else track
    reps = -(-n // cycle.shape[0])
    return np.tile(cycle, (reps, 1))[:n]
