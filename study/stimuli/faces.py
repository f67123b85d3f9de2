"""Stage 3 of a build: the B2F face of every clip under every style it is needed with, and its
ARKit weights, generated or read from ``DIR/faces`` (cached by input key)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from b2f import __version__
from b2f.arkit.captured import captured_arkit
from contracts.face import FPS, expression_of, jaw_of
from contracts.files import atomic_open
from study.stimuli.hashing import BUILD_VERSION, input_key, sha256_array
from study.stimuli.inputs import BuildInputs
from study.stimuli.stimulus_jobs import StimulusJob

#: ``(key, arkit (T, ARKIT_DIM), face (T, FACE_DIM))`` of one generated face
FaceProduct = tuple[str, np.ndarray, np.ndarray]


def save_npz_atomic(path: Path, **arrays: Any) -> None:
    """``np.savez`` to ``path`` atomically."""
    with atomic_open(path) as fh:
        np.savez(fh, **arrays)


class Faces:
    """B2F faces and their ARKit weights per (clip, style), cached in ``DIR/faces``."""

    def __init__(self, inputs: BuildInputs, out_dir: Path):
        self.inputs, self.dir = inputs, out_dir / "faces"
        self.generated = self.reused = 0
        self._arkit: dict[tuple[str, str, str | None], FaceProduct] = {}
        self.version = __version__

    def _face_key(self, clip_id: str, style: str, system: str | None) -> tuple[str, str]:
        """``(face key, style sha256)`` of the face ``system`` (None: the checkpoint) makes."""
        inp, clip = self.inputs, self.inputs.clips[clip_id]
        if system is None:
            style_sha = sha256_array(inp.styles[style])
            return input_key(product="face", clip=clip.key, checkpoint=inp.checkpoint_sha, style=style_sha,
                             toolkit=self.version, build=BUILD_VERSION), style_sha
        source = inp.systems[system]
        style_sha = sha256_array(source.styles[style]) if style in source.styles else ""
        return source.face_key(clip.key, style, self.version, BUILD_VERSION), style_sha

    def arkit(self, clip_id: str, style: str, system: str | None = None) -> FaceProduct:
        """``(key, arkit (T, ARKIT_DIM), face (T, FACE_DIM))``: the face B2F generates from
        ``clip_id``'s body under ``style`` and its ARKit weights (``system``: the face of that
        ``[systems]`` source)."""
        if (clip_id, style, system) in self._arkit:
            return self._arkit[(clip_id, style, system)]
        face_key, style_sha = self._face_key(clip_id, style, system)
        truth = system is not None and self.inputs.systems[system].kind == "truth"
        mapping = self.inputs.arkit_map_sha if truth and self.inputs.arkit_map is not None else ""
        key = input_key(product="arkit", face=face_key, converter=self.inputs.converter_sha,
                        **({"arkit_map": mapping} if mapping else {}))
        path = self.dir / f"{key}.npz"
        cached = self._read(path) if path.is_file() else None
        if cached is not None:
            arkit, face = cached
            self.reused += 1
        else:
            arkit, face = self._generate(path, clip_id, style, system, style_sha)
            self.generated += 1
        self._arkit[(clip_id, style, system)] = (key, arkit, face)
        return key, arkit, face

    @staticmethod
    def _read(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
        try:
            with np.load(path, allow_pickle=False) as z:
                return (z["arkit"].astype(np.float32),
                        np.concatenate([z["expression"], z["jaw"]], axis=1).astype(np.float32))
        except (OSError, ValueError, KeyError):
            return None

    def _generate(self, path: Path, clip_id: str, style: str, system: str | None,
                  style_sha: str) -> tuple[np.ndarray, np.ndarray]:
        inp, clip = self.inputs, self.inputs.clips[clip_id]
        source = None if system is None else inp.systems[system]
        if source is None:
            body = inp.generator.body_input(clip.clip)  # (T, 144), or (T, 66) for a smpl_pose model
            face = np.asarray(inp.generator.generate(body, inp.styles[style]), dtype=np.float32)  # (T, FACE_DIM)
        else:
            face = source.generate(clip, style)
        provenance = {} if source is None else {"system": np.str_(system), "source": np.str_(source.kind)}
        if source is not None and source.kind == "truth":
            captured = captured_arkit(face, clip.clip.capture, inp.converter, inp.arkit_map,
                                      where=f"clip {clip_id} ({clip.path})")
            arkit = captured.arkit  # (T, ARKIT_DIM)
            provenance.update(arkit_method=np.str_(captured.method), arkit_note=np.str_(captured.note))
            if clip.clip.capture is not None:  # the whole captured face, unchanged
                provenance.update(captured_expressions=clip.clip.capture.expressions,
                                  captured_eyes=clip.clip.capture.eyes)
        else:
            arkit = np.asarray(inp.converter.convert(face), dtype=np.float32)  # (T, ARKIT_DIM)
        save_npz_atomic(path, expression=expression_of(face), jaw=jaw_of(face), arkit=arkit,
                        fps=np.int64(FPS), clip=np.str_(clip_id), style_sha256=np.str_(style_sha),
                        checkpoint_sha256=np.str_(inp.checkpoint_sha if source is None else source.identity),
                        converter_sha256=np.str_(inp.converter_sha), **provenance)
        return arkit, face


def generate_faces(jobs: list[StimulusJob], faces: Faces, progress: bool) -> None:
    """Every (clip, style) face the stimuli need, generated or read from the cache."""
    needed = sorted({(side.face_clip, side.style, side.system or "") for job in jobs
                     for side in (job.side_a, job.side_b) if side.face_clip is not None})
    for clip_id, style, system in tqdm(needed, desc="generating faces", unit="face", disable=not progress):
        faces.arkit(clip_id, style, system or None)
