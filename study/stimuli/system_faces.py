"""The faces of the ``[systems]`` face sources (``study.stimuli.systems``), for the builder.

:func:`prepare_systems` validates and loads every source the multi-system experiments use, before
anything is generated or rendered: one ``FaceGenerator`` per checkpoint (the ``[model]`` one is
reused when it is the same file) with the study's style references embedded by *its* style
encoder, one ridge anchor per world (``b2f.evaluation.ridge``, fit on every clip of the world, as
``b2f evaluate`` fits it), and for ``truth`` a check that every clip it shows has a face of its own (a Motion-X clip's face,
or a paired capture's imported with its body: BEAT2, SMPL-X files with expressions).
The builder's face cache (``DIR/faces/<key>.npz``) stores what :meth:`SystemSource.generate`
makes under :meth:`SystemSource.face_key`; a checkpoint system's key is the one the builder uses
for the ``[model]`` faces, so the same checkpoint never generates a face twice.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2f.evaluation.evaluate import RidgeGenerator, ridge_generator
from b2f.inference.face_generator import FaceGenerator
from b2f.mocap.cache import load_face_clip
from b2f.motion.features import face_features, model_body
from b2f.training.dataset import load_clip_set
from contracts.files import sha256_file
from study.manifest.model import MISALIGNED_PREFIX
from study.stimuli.clips import LoadedClip
from study.stimuli.config import StudyConfig, StyleRef
from study.stimuli.hashing import input_key, sha256_array


@dataclass
class SystemSource:
    """One face source that makes faces from bodies: ``kind`` is ``checkpoint``, ``ridge`` or
    ``truth``; ``identity`` the checkpoint's SHA-256 or the ridge world's key; ``styles`` maps the
    builder's style names to a style code (checkpoint) or a ``(1, FACE_DIM)`` mean reference face (ridge)."""

    name: str
    kind: str
    identity: str = ""
    generator: FaceGenerator | RidgeGenerator | None = None
    styles: dict[str, np.ndarray] = field(default_factory=dict)

    def face_key(self, clip_key: str, style: str, version: str, build: int) -> str:
        """The cache key of this source's face of a clip (the clip key covers file and cut)."""
        if self.kind == "truth":
            return input_key(product="face", clip=clip_key, truth=True, build=build)
        if self.kind == "ridge":
            return input_key(product="face", clip=clip_key, ridge=self.identity,
                             style=sha256_array(self.styles[style]), toolkit=version, build=build)
        return input_key(product="face", clip=clip_key, checkpoint=self.identity,
                         style=sha256_array(self.styles[style]), toolkit=version, build=build)

    def generate(self, clip: LoadedClip, style: str) -> np.ndarray:
        """The face ``(T, FACE_DIM)`` of a loaded clip (``study.stimuli.clips.LoadedClip``)."""
        if self.kind == "truth":
            return face_features(clip.clip)
        if self.kind == "ridge":
            return np.asarray(self.generator.generate(model_body(clip.clip, "features"), self.styles[style]),
                              dtype=np.float32)
        body = self.generator.body_input(clip.clip)
        return np.asarray(self.generator.generate(body, self.styles[style]), dtype=np.float32)


def _uses(config: StudyConfig, main_clips: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Per source system: the styles (name -> (ref, table)) and clips its faces are needed for."""
    uses: dict[str, dict[str, Any]] = {}
    for i, exp in enumerate(config.experiments):
        if exp.design == "pairwise":
            continue
        style = ("study", config.style, "[style]") if exp.style is None else (
            f"experiment:{exp.name}", exp.style, f"[experiments[{i}].style]")
        names = list(exp.systems)
        if exp.design == "appropriateness":
            names += [MISALIGNED_PREFIX + n for n in exp.systems]
        for name in names:
            system = config.systems[name]
            if system.kind == "static":
                continue
            source = system.of if system.kind == "misaligned" else name
            use = uses.setdefault(source, {"styles": {}, "clips": set()})
            use["styles"][style[0]] = style[1:]
            use["clips"].update(exp.clips or main_clips)
    return uses


def style_face(ref: StyleRef, where: str, config: StudyConfig, clip_paths: dict[str, Path]) -> np.ndarray:
    """The ``(1, FACE_DIM)`` mean face of a style reference (the ridge anchor reads only the mean
    expression, so an interpolation is the interpolation of the means)."""
    src = config.source_path
    if ref.kind == "interpolate":
        a = style_face(ref.a, f"{where[:-1]}.interpolate.a]", config, clip_paths)
        b = style_face(ref.b, f"{where[:-1]}.interpolate.b]", config, clip_paths)
        return ((1.0 - ref.ratio) * a + ref.ratio * b).astype(np.float32)
    if ref.kind == "embedding":
        raise ValueError(f"{src}: {where} embedding: a ridge system needs a style reference with a face "
                         "(clip = PATH or clip_id = ID), not a B2F style embedding")
    path = clip_paths[ref.clip_id] if ref.clip_id is not None else ref.path
    face = face_features(load_face_clip(path))
    if ref.frames is not None:
        face = face[ref.frames[0]:ref.frames[1]]
    return face.mean(0, keepdims=True).astype(np.float32)


def prepare_systems(config: StudyConfig, clips: dict[str, LoadedClip], clip_paths: dict[str, Path], *,
                    main_clips: tuple[str, ...], generator: FaceGenerator, checkpoint_sha: str,
                    styles: dict[str, np.ndarray],
                    embed: Callable[[StyleRef, str, FaceGenerator], np.ndarray]) -> dict[str, SystemSource]:
    """Load and check every face source the multi-system experiments use (see module doc).

    ``generator`` / ``checkpoint_sha`` / ``styles`` are the ``[model]`` checkpoint's;
    ``embed(ref, table, generator)`` resolves a style reference with another generator.
    Raises ``ValueError`` / ``FileNotFoundError`` naming the file, ``[systems.NAME]`` and the key.
    """
    src = config.source_path
    sources: dict[str, SystemSource] = {}
    generators: dict[Path | None, tuple[FaceGenerator, str]] = {config.model.checkpoint: (generator, checkpoint_sha)}
    for name, use in _uses(config, main_clips).items():
        system = config.systems[name]
        table = f"[systems.{name}]"
        used_clips = sorted(use["clips"])
        if system.kind == "checkpoint":
            path = system.checkpoint
            if path is not None and not path.is_file():
                raise FileNotFoundError(f"{src}: {table} checkpoint: {path} not found")
            if path not in generators:
                try:
                    gen = FaceGenerator.from_checkpoint(path, device=config.model.device)
                except Exception as exc:  # noqa: BLE001 - any failure to load means "bad checkpoint"
                    raise ValueError(f"{src}: {table} checkpoint: {path} is not a usable B2F checkpoint "
                                     f"({type(exc).__name__}: {exc})") from None
                generators[path] = (gen, gen.sha256)
            gen, sha = generators[path]
            same = path == config.model.checkpoint
            codes = {s: styles[s] if same else embed(ref, where, gen) for s, (ref, where) in use["styles"].items()}
            sources[name] = SystemSource(name, "checkpoint", sha, gen, codes)
        elif system.kind == "ridge":
            sources[name] = _ridge(config, name, system.world, use, clip_paths)
        elif system.kind == "truth":
            for cid in used_clips:
                clip = clips[cid]
                if clip.clip.capture is None and (clip.source.format != "motionx"
                                                  or not np.any(face_features(clip.clip))):
                    raise ValueError(f"{src}: {table} kind: clip {cid!r} ({clip.path}) has no face of its own "
                                     f"({clip.source.format}); kind = \"truth\" needs clips with captured faces "
                                     "(Motion-X clips with faces, or paired captures such as BEAT2 .npz)")
            sources[name] = SystemSource(name, "truth", "truth")
        else:  # pragma: no cover - _uses maps misaligned to its source and skips static
            raise AssertionError(system.kind)
    return sources


def _ridge(config: StudyConfig, name: str, world: Path, use: dict[str, Any],
           clip_paths: dict[str, Path]) -> SystemSource:
    """The ridge anchor fit on every clip of ``world`` (``b2f.evaluation.evaluate.ridge_generator``)."""
    src, table = config.source_path, f"[systems.{name}]"
    if not world.is_dir():
        raise FileNotFoundError(f"{src}: {table} world: {world} not found")
    try:
        clip_set = load_clip_set(world, "features")
    except (ValueError, OSError) as exc:
        raise ValueError(f"{src}: {table} world: {exc}") from None
    if not any(np.any(f) for f in clip_set.faces):
        raise ValueError(f"{src}: {table} world: no clip of {world} has a face to fit the ridge anchor on")
    identity = input_key(kind="ridge", clips=sorted(
        (nm, sha256_file(p)) for nm, p in zip(clip_set.names, clip_set.paths, strict=True)))
    faces = {s: style_face(ref, where, config, clip_paths) for s, (ref, where) in use["styles"].items()}
    return SystemSource(name, "ridge", identity, ridge_generator(clip_set), faces)
