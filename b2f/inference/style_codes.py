"""Style-code tools: save/load, interpolation, time-varying transitions, latent perturbation.

A style code is ``(D*K,)`` float32 (D=12 groups of K=16 for the categorical style). Files are
``.npz`` with ``embedding`` and ``meta_json`` (source, checkpoint sha256, groups, classes).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from contracts.files import atomic_open


def save_embedding(path: str | Path, embedding: np.ndarray, meta: dict | None = None) -> Path:
    """Write a style code atomically as ``.npz`` (``embedding``, ``meta_json``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path) as fh:
        np.savez(fh, embedding=np.asarray(embedding, np.float32), meta_json=json.dumps(meta or {}))
    return path


def load_embedding(path: str | Path) -> tuple[np.ndarray, dict]:
    """Read a style code written by :func:`save_embedding` -> ``(embedding (D*K,), meta)``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: style embedding not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            emb = z["embedding"].astype(np.float32)
            meta = json.loads(str(z["meta_json"])) if "meta_json" in z else {}
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{path}: not a style-embedding file ({exc})") from None
    if emb.ndim != 1:
        raise ValueError(f"{path}: embedding must be 1-D, got shape {emb.shape}")
    return emb, meta


def is_embedding_file(path: str | Path) -> bool:
    """True for an ``.npz`` holding an ``embedding`` array."""
    path = Path(path)
    if path.suffix.lower() != ".npz" or not path.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            return "embedding" in z
    except (OSError, ValueError):
        return False


def interpolate(a: np.ndarray, b: np.ndarray, ratio: float) -> np.ndarray:
    """``(1 - ratio) a + ratio b``; ratio 0 gives ``a``, 1 gives ``b`` (codes ``(D*K,)``)."""
    if not 0.0 <= ratio <= 1.0:
        raise ValueError(f"interpolation ratio must be in [0, 1], got {ratio}")
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    if a.shape != b.shape:
        raise ValueError(f"style codes differ in shape: {a.shape} vs {b.shape}")
    return ((1.0 - ratio) * a + ratio * b).astype(np.float32)


def transition(a: np.ndarray, b: np.ndarray, n_frames: int, start: int, stop: int) -> np.ndarray:
    """Per-frame codes ``(n_frames, D*K)``: ``a`` before ``start``, ``b`` from ``stop`` on,
    linear in between (use with ``FaceGenerator.generate``)."""
    if not 0 <= start <= stop <= n_frames:
        raise ValueError(f"transition needs 0 <= start <= stop <= n_frames, got {start}, {stop}, {n_frames}")
    t = np.arange(n_frames, dtype=np.float32)
    ratio = np.clip((t - start) / max(stop - start, 1), 0.0, 1.0) if stop > start else (t >= start).astype(np.float32)
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    return ((1.0 - ratio)[:, None] * a[None] + ratio[:, None] * b[None]).astype(np.float32)


def perturb(code: np.ndarray, k: int, groups: int = 12, classes: int = 16,
            rng: np.random.Generator | int | None = None) -> tuple[np.ndarray, list[int]]:
    """The paper's perturbation test: in ``k`` randomly chosen groups of the one-hot code move
    the active entry to another random index. Returns ``(new code, changed groups)``.

    Soft codes are first made one-hot by their argmax per group. Entries after the
    ``groups * classes`` one-hots (the resting face of a ``style_rest_face`` model, F20) are kept.
    """
    code = np.asarray(code, np.float32)
    n = groups * classes
    if code.ndim != 1 or code.size < n:
        raise ValueError(f"code must be ({n},) or longer, got {code.shape}")
    code, rest = code[:n], code[n:]
    if not 0 <= k <= groups:
        raise ValueError(f"k must be in [0, {groups}], got {k}")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    active = code.reshape(groups, classes).argmax(axis=1)
    chosen = sorted(rng.choice(groups, size=k, replace=False).tolist())
    for g in chosen:
        others = [c for c in range(classes) if c != active[g]]
        active[g] = rng.choice(others)
    out = np.zeros((groups, classes), np.float32)
    out[np.arange(groups), active] = 1.0
    return np.concatenate([out.reshape(-1), rest]), chosen
