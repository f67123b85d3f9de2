"""The linear ARKit -> FLAME map used to author the synthetic world's faces.

Format (EMAGE/BEAT2's ``mat_final.npy``): a ``(51, 103)`` matrix ``M``; row ``i`` is the FLAME
vector ``[expression 100, jaw 3]`` of ARKit shape ``i`` at weight 1, so a frame maps as
``flame = arkit @ M`` with ``arkit`` ``(T, 51)``. Rows are taken in
:data:`b2f.arkit.names.ARKIT_NAMES` order (a user's file in another order must be permuted first).

The built-in default (:func:`default_arkit_to_flame`) is fixed and seeded:

* every shape except the three jaw shapes gets one **primary** FLAME expression component (48
  distinct components among 0..49, drawn without replacement) with weight ``±U(1.0, 2.0)`` and
  two **secondary** components among 0..49 with weights ``N(0, 0.3²)``;
* ``jawOpen`` -> jaw rotation 0.35 rad about x plus a small expression term (0.3); ``jawLeft`` /
  ``jawRight`` -> +/-0.12 rad about y plus 0.5 on one of the two components the primaries left
  free; ``jawForward`` is a normal shape (expression only);
* components 50..99 stay zero (B2F uses the first 50 expression coefficients only).

So the map is injective on the 51 ARKit weights, and a learned FLAME -> ARKit converter has to
recover a real mixing.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path

import numpy as np

from b2f.arkit.names import ARKIT_INDEX, N_ARKIT
from contracts.face import EXPR_DIM

logger = logging.getLogger(__name__)

FLAME_EXPR_DIM = 100
FLAME_DIM = FLAME_EXPR_DIM + 3  # 103 = [expr 100, jaw 3]
DEFAULT_MAP_SEED = 20250607
JAW_OPEN_RAD = 0.35
JAW_SIDE_RAD = 0.12
_JAW_SHAPES = ("jawOpen", "jawLeft", "jawRight")


def default_arkit_to_flame() -> np.ndarray:
    """The built-in ``(51, 103)`` float32 map (see the module docstring for its rules)."""
    return _default_map().copy()


@functools.lru_cache(maxsize=1)
def _default_map() -> np.ndarray:
    rng = np.random.default_rng(DEFAULT_MAP_SEED)
    m = np.zeros((N_ARKIT, FLAME_DIM), dtype=np.float64)
    jaw_idx = {ARKIT_INDEX[n] for n in _JAW_SHAPES}
    others = [i for i in range(N_ARKIT) if i not in jaw_idx]
    perm = rng.permutation(EXPR_DIM)
    primaries, jaw_side_comps = perm[: len(others)], perm[len(others) :]
    for i, comp in zip(others, primaries, strict=True):
        m[i, comp] = rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 2.0)
        for sec in rng.choice(EXPR_DIM, size=2, replace=False):
            if sec != comp:
                m[i, sec] += rng.normal(0.0, 0.3)
    jo = ARKIT_INDEX["jawOpen"]
    m[jo, FLAME_EXPR_DIM + 0] = JAW_OPEN_RAD
    m[jo, rng.integers(EXPR_DIM)] += 0.3
    # FLAME jaw: +y turns the chin to the character's left
    m[ARKIT_INDEX["jawLeft"], FLAME_EXPR_DIM + 1] = JAW_SIDE_RAD
    m[ARKIT_INDEX["jawRight"], FLAME_EXPR_DIM + 1] = -JAW_SIDE_RAD
    # the two components left over by the primaries give the side shapes their own lip motion
    m[ARKIT_INDEX["jawLeft"], jaw_side_comps[0]] = 0.5
    m[ARKIT_INDEX["jawRight"], jaw_side_comps[1]] = 0.5
    return m.astype(np.float32)


def load_arkit_to_flame(path: str | Path | None = None) -> np.ndarray:
    """The ARKit -> FLAME matrix ``(51, 103)`` float32: the built-in default when ``path`` is
    None, else a user's ``mat_final.npy``-format file."""
    if path is None:
        return default_arkit_to_flame()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: ARKit->FLAME matrix file not found")
    try:
        m = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(
            f"{path}: unreadable ARKit->FLAME matrix ({type(exc).__name__}: {exc})"
        ) from None
    m = np.asarray(m)
    if m.shape != (N_ARKIT, FLAME_DIM):
        hint = (
            " (transposed? expected rows = ARKit shapes)" if m.shape == (FLAME_DIM, N_ARKIT) else ""
        )
        raise ValueError(
            f"{path}: ARKit->FLAME matrix must be ({N_ARKIT}, {FLAME_DIM}), got {m.shape}{hint}"
        )
    if m.dtype.kind not in "fiu" or not np.all(np.isfinite(m)):
        raise ValueError(f"{path}: ARKit->FLAME matrix must be finite numbers")
    logger.info("loaded ARKit->FLAME matrix from %s", path)
    return m.astype(np.float32)


def arkit_to_flame(arkit: np.ndarray, matrix: np.ndarray | None = None) -> np.ndarray:
    """Map ARKit weights ``(..., 51)`` to FLAME ``(..., 103)`` = ``[expr 100, jaw 3]``."""
    m = default_arkit_to_flame() if matrix is None else np.asarray(matrix, dtype=np.float32)
    arkit = np.asarray(arkit, dtype=np.float32)
    if arkit.shape[-1] != N_ARKIT:
        raise ValueError(f"ARKit weights must have last dimension {N_ARKIT}, got {arkit.shape}")
    return arkit @ m


def flame_to_b2f_face(flame: np.ndarray) -> np.ndarray:
    """FLAME ``(..., 103)`` -> internal B2F face ``(..., 53)`` = ``[expr 0..49, jaw 3]``."""
    flame = np.asarray(flame, dtype=np.float32)
    return np.concatenate([flame[..., :EXPR_DIM], flame[..., FLAME_EXPR_DIM:]], axis=-1)
