"""The study's conditions as side specifications of the same body motion.

* ``aligned`` -- the face generated from this body (the caller's ARKit track).
* ``static`` -- a neutral face (all ARKit weights 0).
* ``misaligned`` -- a face generated from another body (the caller supplies that ARKit track,
  chosen under a derangement); looped or cut to the body's length.
* ``step`` -- the catch trial: the body pose is held and changed once per second
  (:func:`step_body`), with a static face.
"""

from __future__ import annotations

import numpy as np

from b2f.arkit.names import N_ARKIT
from b2f.motion.skeleton import Skeleton
from render.motion import BodyMotion, SideSpec

CONDITIONS: tuple[str, ...] = ("aligned", "static", "misaligned", "step")


def neutral_face(n_frames: int) -> np.ndarray:
    """``(T, 51)`` zeros: the neutral ARKit face."""
    return np.zeros((n_frames, N_ARKIT), dtype=np.float32)


def step_indices(n_frames: int, hold: int = 30) -> np.ndarray:
    """``(T,)`` frame index shown at each frame: ``(t // hold) * hold``."""
    if hold <= 0:
        raise ValueError(f"step hold must be positive, got {hold}")
    return (np.arange(n_frames) // hold) * hold


def step_body(body: BodyMotion, hold: int = 30) -> BodyMotion:
    """The body pose (and position) held for ``hold`` frames, then jumping to the current one."""
    return body.take(step_indices(body.n_frames, hold))


def fit_length(track: np.ndarray, n_frames: int) -> np.ndarray:
    """A face track cut or looped to ``n_frames`` rows."""
    track = np.asarray(track)
    if len(track) == 0:
        raise ValueError("face track has no frames")
    return track[np.arange(n_frames) % len(track)]


def condition_side(
    condition: str,
    body: BodyMotion,
    arkit: np.ndarray | None = None,
    other_arkit: np.ndarray | None = None,
    skeleton: Skeleton | None = None,
    hold: int = 30,
) -> SideSpec:
    """The :class:`SideSpec` of ``condition`` for ``body``.

    Parameters
    ----------
    condition : one of :data:`CONDITIONS`.
    body : the pair's body motion (``T`` frames).
    arkit : ``(T, 51)`` the face generated from ``body`` (``aligned``).
    other_arkit : ``(T', 51)`` a face generated from another body (``misaligned``).
    skeleton : passed through to the side.
    hold : frames per held pose (``step``).
    """
    t = body.n_frames
    if condition == "aligned":
        if arkit is None:
            raise ValueError("condition 'aligned' needs the ARKit track generated from this body")
        return SideSpec(body, fit_length(arkit, t), skeleton)
    if condition == "static":
        return SideSpec(body, neutral_face(t), skeleton)
    if condition == "misaligned":
        if other_arkit is None:
            raise ValueError("condition 'misaligned' needs the ARKit track of another body")
        return SideSpec(body, fit_length(other_arkit, t), skeleton)
    if condition == "step":
        return SideSpec(step_body(body, hold), neutral_face(t), skeleton)
    raise ValueError(f"unknown condition {condition!r}; choose from {', '.join(CONDITIONS)}")
