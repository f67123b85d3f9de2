"""Stage 2b: the B2F checkpoint and the ARKit converter of ``[model]``, and every style reference
resolved to its embedding."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from b2f.arkit.converter import ArkitConverter, default_checkpoint_path
from b2f.inference.face_generator import FaceGenerator
from b2f.inference.style_codes import interpolate, load_embedding
from b2f.mocap.cache import load_face_clip
from b2f.motion.features import face_features
from contracts.files import sha256_file
from study.stimuli.config import StudyConfig, StyleRef
from study.stimuli.hashing import input_key, sha256_array


def load_models(config: StudyConfig, generator: FaceGenerator | None = None
                ) -> tuple[FaceGenerator, ArkitConverter, str, str]:
    """``(generator, converter, checkpoint sha256, converter sha256)``; ``generator`` replaces the
    ``[model] checkpoint``'s when given. Errors name the study file and the key."""
    ckpt, conv = config.model.checkpoint, config.model.converter
    for what, path in (("checkpoint", ckpt), ("converter", conv)):
        if path is not None and not path.is_file():
            raise FileNotFoundError(f"{config.source_path}: [model] {what}: {path} not found")
    try:
        if generator is None:
            generator = FaceGenerator.from_checkpoint(ckpt, device=config.model.device)
    except (FileNotFoundError, ValueError) as exc:
        raise ValueError(f"{config.source_path}: [model] checkpoint: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - any failure to load means "bad checkpoint"
        raise ValueError(f"{config.source_path}: [model] checkpoint: {ckpt or 'default'} is not a "
                         f"usable B2F checkpoint ({type(exc).__name__}: {exc})") from None
    try:
        converter = ArkitConverter.from_checkpoint(conv)
    except (FileNotFoundError, ValueError) as exc:
        raise ValueError(f"{config.source_path}: [model] converter: {exc}") from None
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"{config.source_path}: [model] converter: {conv or 'default'} is not a "
                         f"usable converter checkpoint ({type(exc).__name__}: {exc})") from None
    ckpt_sha = getattr(generator, "sha256", "") or _state_sha(generator)
    conv_sha = sha256_file(conv if conv is not None else default_checkpoint_path())
    return generator, converter, ckpt_sha, conv_sha


def _state_sha(generator: FaceGenerator) -> str:
    model = getattr(generator, "model", None)
    if model is None:
        raise ValueError("cannot identify the B2F checkpoint (no path, no model)")
    return input_key(**{k: sha256_array(v.detach().cpu().numpy()) for k, v in model.state_dict().items()})


def style_embedding(ref: StyleRef, where: str, config: StudyConfig, clip_paths: dict[str, Path],
                    generator: FaceGenerator) -> np.ndarray:
    """Resolve a style reference to its ``(D,)`` embedding."""
    src = config.source_path
    if ref.kind == "interpolate":
        a = style_embedding(ref.a, f"{where[:-1]}.interpolate.a]", config, clip_paths, generator)
        b = style_embedding(ref.b, f"{where[:-1]}.interpolate.b]", config, clip_paths, generator)
        return np.asarray(interpolate(a, b, ref.ratio), dtype=np.float32)
    if ref.kind == "embedding":
        if not ref.path.is_file():
            raise FileNotFoundError(f"{src}: {where} embedding: {ref.path} not found")
        try:
            return np.asarray(load_embedding(ref.path)[0], dtype=np.float32).reshape(-1)
        except (ValueError, OSError) as exc:
            raise ValueError(f"{src}: {where} embedding: {exc}") from None
    face = _style_face(ref, where, config, clip_paths)
    return np.asarray(generator.style_embedding(face), dtype=np.float32).reshape(-1)


def _style_face(ref: StyleRef, where: str, config: StudyConfig, clip_paths: dict[str, Path]) -> np.ndarray:
    """A clip's face (by path or by pool id), optionally a frame range; the file, untrimmed."""
    src = config.source_path
    if ref.clip_id is not None:
        if ref.clip_id not in clip_paths:
            raise ValueError(f"{src}: {where} clip_id: no clip {ref.clip_id!r} in the pool")
        path = clip_paths[ref.clip_id]
    else:
        path = ref.path
        if not path.is_file():
            raise FileNotFoundError(f"{src}: {where} clip: {path} not found")
    try:
        face = face_features(load_face_clip(path))  # (U, FACE_DIM)
    except ValueError as exc:
        raise ValueError(f"{src}: {where}: {exc}") from None
    if ref.frames is not None:
        start, stop = ref.frames
        if stop > face.shape[0]:
            raise ValueError(f"{src}: {where} frames: [{start}, {stop}) exceeds the clip's "
                             f"{face.shape[0]} frames")
        face = face[start:stop]
    return face
