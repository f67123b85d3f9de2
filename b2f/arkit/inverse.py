"""ARKit weights of a captured FLAME face by the exact inverse of a known ARKit -> FLAME map.

BEAT2's faces are 51 ARKit weights mapped linearly to FLAME by EMAGE's ``mat_final.npy``
(``flame = arkit @ M``, ``M (51, 103)``, :mod:`b2f.arkit.flame_map`). With the researcher's ``M``,
the weights are recovered per frame by bounded least squares,
``argmin_{0 <= w <= 1} ||w M - flame||``: the unconstrained least-squares solution where it lies
in ``[0, 1]`` (every frame of an exact image of valid weights), scipy's ``lsq_linear`` (BVLS)
for the frames where it does not. The residual per frame says how far the face is from the map's
image (0 up to float error for BEAT2 with its own ``mat_final.npy``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from b2f.arkit.flame_map import FLAME_DIM
from b2f.arkit.names import N_ARKIT

logger = logging.getLogger(__name__)

#: the unconstrained solution is taken as is where every weight lies within this of [0, 1]
_INSIDE_TOL = 1e-6


@dataclass
class InverseResult:
    """Weights ``arkit (T, 51)`` in [0, 1], the per-frame residual ``residual (T,)`` (l2 norm of
    ``arkit @ M - flame``) and its relative size ``relative (T,)`` (residual / ||flame||)."""

    arkit: np.ndarray
    residual: np.ndarray
    relative: np.ndarray

    def summary(self) -> str:
        """One line: the largest and median residual."""
        if self.residual.size == 0:
            return "no frames"
        return (f"residual max {self.residual.max():.2e} (relative {self.relative.max():.2e}), "
                f"median {np.median(self.residual):.2e}")


def arkit_from_flame(flame103: np.ndarray, matrix: np.ndarray) -> InverseResult:
    """The bounded least-squares inverse of ``flame = arkit @ matrix`` (see the module docstring).

    Parameters
    ----------
    flame103 : ``(T, 103)`` ``[expression 100, jaw 3]``.
    matrix : ``(51, 103)`` ARKit -> FLAME map.
    """
    flame = np.asarray(flame103, np.float64)
    m = np.asarray(matrix, np.float64)
    if m.shape != (N_ARKIT, FLAME_DIM):
        raise ValueError(f"ARKit->FLAME matrix must be ({N_ARKIT}, {FLAME_DIM}), got {m.shape}")
    if flame.ndim != 2 or flame.shape[1] != FLAME_DIM:
        raise ValueError(f"FLAME face must be (T, {FLAME_DIM}) [expression 100, jaw 3], got {flame.shape}")
    a = m.T  # (103, 51): flame_t = A w_t
    w, *_ = np.linalg.lstsq(a, flame.T, rcond=None)  # (51, T)
    w = w.T
    outside = np.flatnonzero(((w < -_INSIDE_TOL) | (w > 1 + _INSIDE_TOL)).any(axis=1))
    for t in outside:
        w[t] = lsq_linear(a, flame[t], bounds=(0.0, 1.0), method="bvls").x
    w = np.clip(w, 0.0, 1.0)
    residual = np.linalg.norm(w @ m - flame, axis=1)
    relative = residual / np.maximum(np.linalg.norm(flame, axis=1), 1e-12)
    if outside.size:
        logger.info("ARKit inverse: %d of %d frames needed the bounds", outside.size, len(w))
    return InverseResult(w.astype(np.float32), residual.astype(np.float32), relative.astype(np.float32))
