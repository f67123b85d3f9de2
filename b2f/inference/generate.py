"""Facial motion for a body clip with a style reference, written as ``.npz`` (``b2f generate``).

Output keys (docs/architecture.md): ``expression (T, 50)``, ``jaw (T, 3)`` float32, ``fps`` (30)
and ``meta_json`` (checkpoint sha256, style source, variant, seed, toolkit version, windowing).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import torch

from b2f import __version__
from b2f.inference.face_generator import DEFAULT_OVERLAP, DEFAULT_WINDOW, FaceGenerator
from b2f.inference.ood import describe
from b2f.inference.style_codes import is_embedding_file, load_embedding
from b2f.mocap.cache import load_any_clip, load_face_clip
from b2f.motion.face import split_face
from b2f.motion.features import face_features
from contracts.face import FPS
from contracts.files import atomic_open

logger = logging.getLogger(__name__)


def write_face_npz(path: str | Path, face: np.ndarray, meta: dict, fps: int = FPS) -> Path:
    """Write ``(T, 53)`` internal-order faces as the generated-face ``.npz``, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    expr, jaw = split_face(np.asarray(face, np.float32))
    with atomic_open(path) as fh:
        np.savez(fh, expression=expr, jaw=jaw, fps=np.int64(fps), meta_json=json.dumps(meta))
    return path


def load_style(gen: FaceGenerator, source: str | Path) -> tuple[np.ndarray, str]:
    """A style code from an embedding ``.npz`` or a Motion-X clip -> ``(code, kind)``."""
    source = Path(source)
    if is_embedding_file(source):
        emb, _ = load_embedding(source)
        if emb.shape != (gen.config.style_code_dim,):
            raise ValueError(f"{source}: embedding has {emb.shape[0]} values, the model expects {gen.config.style_code_dim}")
        return emb, "embedding"
    return gen.style_embedding(face_features(load_face_clip(source))), "clip"


def generate_file(ckpt: str | Path | None, body: str | Path, style: str | Path, out: str | Path,
                  seed: int = 0, window: int = DEFAULT_WINDOW, overlap: int = DEFAULT_OVERLAP) -> Path:
    """Generate faces for the clip ``body`` in the style of ``style`` and write ``out``.

    ``body`` is a Motion-X clip, or a ``.bvh`` / AMASS ``.npz`` imported on the fly with the default
    options (``b2f.mocap.load_any_clip``, cached by content hash in ``$B2F_CACHE_DIR/imports`` or
    ``~/.cache/b2f/imports``).
    """
    torch.manual_seed(seed)
    gen = FaceGenerator.from_checkpoint(ckpt)
    gen.window, gen.overlap = window, overlap
    b = gen.body_input(load_any_clip(body))
    ood = gen.ood(b)
    if ood is not None and ood.out_of_range:
        logger.warning("%s: %s; the face may stand still (train on such bodies: docs/model.md)", body, describe(ood))
    code, style_kind = load_style(gen, style)
    face = gen.generate(b, code)
    meta = {"checkpoint": str(ckpt) if ckpt else "default", "checkpoint_sha256": gen.sha256,
            "body_source": str(body), "style_source": str(style), "style_kind": style_kind,
            "variant": gen.variant, "preset": gen.config.preset, "seed": seed,
            "window": window, "overlap": overlap, "toolkit_version": __version__,
            "ood": ood.to_dict() if ood is not None else None}
    return write_face_npz(out, face, meta)

