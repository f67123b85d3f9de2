"""``b2f render``: one side-by-side stimulus from files.

    b2f render --body CLIP.npy --face-a FACE_A.npz --face-b ARKIT_B.npy --out OUT.mp4

The body is a Motion-X clip, or a ``.bvh`` / AMASS ``.npz`` imported on the fly with the default
options (``b2f.mocap.load_any_clip``, cached by content hash).

A face file is either a generated FLAME face ``.npz`` (``expression (T, 50)``, ``jaw (T, 3)``),
turned into ARKit weights by the FLAME->ARKit converter (``--converter CKPT``, default: the
converter's own default), or an ARKit ``.npy`` ``(T, 51)`` used as it is. ``--face-b static``
gives the neutral face and ``--face-b step`` the step-motion catch condition.
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np

from b2f.arkit.converter import (
    ArkitConverter,  # lazily: only a FLAME .npz face needs the converter (torch)
)
from b2f.arkit.names import N_ARKIT
from b2f.mocap.cache import load_any_clip
from contracts.face import EXPR_DIM, FACE_DIM, JAW_DIM
from render.character.rig import load_rig
from render.conditions import neutral_face, step_body
from render.config import RenderConfig
from render.gl import configure
from render.motion import BodyMotion, SideSpec
from render.stimulus import render_pair

logger = logging.getLogger(__name__)

SPECIAL_FACES = ("static", "step")


def load_face(path: Path) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(arkit (T, 51) or None, flame (T, 53) or None)`` from a face file."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: face file not found")
    if path.suffix == ".npy":
        arkit = np.load(path)
        if arkit.ndim != 2 or arkit.shape[1] != N_ARKIT:
            raise ValueError(f"{path}: an ARKit .npy must be (T, {N_ARKIT}), got {arkit.shape}")
        return arkit.astype(np.float32), None
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("expression", "jaw") if k not in z.files]
            if missing:
                raise ValueError(f"{path}: a face .npz needs expression (T, 50) and jaw (T, 3); missing {', '.join(missing)}")
            expr, jaw = np.asarray(z["expression"], np.float32), np.asarray(z["jaw"], np.float32)
        if expr.ndim != 2 or expr.shape[1] != EXPR_DIM or jaw.shape != (len(expr), JAW_DIM):
            raise ValueError(f"{path}: expression {expr.shape} / jaw {jaw.shape} must be (T, 50) / (T, 3)")
        return None, np.concatenate([expr, jaw], axis=1)
    raise ValueError(f"{path}: face file must be .npz (FLAME) or .npy (ARKit), got {path.suffix or 'no suffix'!r}")


def _to_arkit(flame: np.ndarray, converter: Path | None) -> np.ndarray:
    return np.asarray(ArkitConverter.from_checkpoint(converter).convert(flame), dtype=np.float32)


def render_files(
    body: Path,
    face_a: str,
    face_b: str,
    out: Path,
    converter: Path | None = None,
    poster: Path | None = None,
    smplx_model: Path | None = None,
    character: Path | None = None,
    character_mapping: Path | None = None,
    width: int = 512,
    height: int = 512,
    max_frames: int | None = None,
):
    """Render one pair from files (see the module docstring); returns ``StimulusInfo``."""
    if out.exists() and out.is_dir():
        raise IsADirectoryError(f"{out}: output must be a file path")
    clip = load_any_clip(body)
    motion = BodyMotion.from_clip(clip)
    t = motion.n_frames if max_frames is None else min(motion.n_frames, max_frames)
    config = RenderConfig.for_size(width, height, smplx_model=smplx_model, character=character,
                                   character_mapping=character_mapping)
    if character is not None:
        load_rig(character, character_mapping)  # a bad character fails before the clip is read

    def side(spec: str) -> SideSpec:
        if spec in SPECIAL_FACES:
            b = step_body(motion) if spec == "step" else motion
            if smplx_model is not None:
                return SideSpec(b.take(np.arange(t)), flame=np.zeros((t, FACE_DIM), np.float32))
            return SideSpec(b.take(np.arange(t)), neutral_face(t))
        arkit, flame = load_face(Path(spec))
        n = len(arkit) if arkit is not None else len(flame)
        if n < t:
            logger.warning("%s has %d frames, the body %d: using the first %d", spec, n, t, n)
        return _side_from_face(motion, arkit, flame, min(t, n), converter, smplx_model is not None)

    a, b = side(face_a), side(face_b)
    n = min(a.n_frames, b.n_frames)
    a, b = _cut(a, n), _cut(b, n)
    return render_pair(a, b, out, config, poster=poster)


def _side_from_face(motion, arkit, flame, t, converter, smplx: bool):
    body = motion.take(np.arange(t))
    if smplx:
        if flame is None:
            raise ValueError("--smplx-model renders FLAME faces (.npz); an ARKit .npy cannot drive it")
        return SideSpec(body, flame=flame[:t])
    if arkit is None:
        arkit = _to_arkit(flame, converter)
    return SideSpec(body, arkit[:t])


def _cut(spec, n: int):
    idx = np.arange(n)
    return SideSpec(
        spec.body.take(idx),
        None if spec.arkit is None else spec.arkit[:n],
        spec.skeleton,
        None if spec.flame is None else spec.flame[:n],
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f render", description="Render a side-by-side stimulus video (A | B) from files.")
    p.add_argument("--body", type=Path, required=True, help="body clip: Motion-X .npy (T, 322) / .npz, .bvh or AMASS .npz")
    p.add_argument("--face-a", required=True, help="face of side A: FLAME .npz, ARKit .npy, 'static' or 'step'")
    p.add_argument("--face-b", required=True, help="face of side B: FLAME .npz, ARKit .npy, 'static' or 'step'")
    p.add_argument("--out", type=Path, required=True, help="output .mp4")
    p.add_argument("--poster", type=Path, default=None, help="also write the middle frame as PNG")
    p.add_argument("--converter", type=Path, default=None, help="FLAME->ARKit converter checkpoint")
    p.add_argument("--smplx-model", type=Path, default=None, help="render your SMPL-X model file (.npz) instead of the avatar")
    p.add_argument("--character", type=Path, default=None, help="render a glTF 2.0 / GLB / VRM character instead of the avatar")
    p.add_argument("--character-mapping", type=Path, default=None, help="the character's mapping TOML (default: <character>.mapping.toml)")
    p.add_argument("--size", type=int, default=512, help="pixels per side (square, even)")
    p.add_argument("--max-frames", type=int, default=None, help="render at most this many frames")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    configure()  # entry point: choose EGL/OSMesa before pyrender is imported
    if args.character is not None and args.smplx_model is not None:
        raise ValueError("--character and --smplx-model: give one of them")
    if args.smplx_model is not None and not args.smplx_model.is_file():
        raise FileNotFoundError(f"{args.smplx_model}: SMPL-X model file not found")
    info = render_files(
        args.body, args.face_a, args.face_b, args.out, converter=args.converter, poster=args.poster,
        smplx_model=args.smplx_model, character=args.character, character_mapping=args.character_mapping, width=args.size, height=args.size, max_frames=args.max_frames,
    )  # fmt: skip
    record = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(info).items()}
    print(json.dumps(record, indent=2))
    return 0
