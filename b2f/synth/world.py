"""The synthetic world: clips whose faces are caused by their bodies and styled by a persona.

:func:`synth_clip` makes one clip; :func:`generate_world` writes a whole dataset in the Motion-X
layout of ``docs/architecture.md``. Rules: ``docs/synthetic_world.md``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from b2f import __version__
from b2f.arkit.flame_map import FLAME_DIM, FLAME_EXPR_DIM, arkit_to_flame, load_arkit_to_flame
from b2f.motion.motionx import FPS, MotionXClip, save_clip
from b2f.synth.body import CAUSES, IMPULSE_CAUSES, synth_body
from b2f.synth.causes import clip_causes
from b2f.synth.face_rules import Persona, author_face, draw_persona
from contracts.face import EXPR_DIM
from contracts.files import atomic_open

logger = logging.getLogger(__name__)

GENERATOR_VERSION = 2  # 2: causes detected on the body (b2f.synth.causes), not planned by the actions;
# the gesture and nod rules
SUBSET = "synthetic"


@dataclass
class SynthClip:
    """One synthetic clip: the Motion-X clip, its ARKit ground truth ``(T, 51)`` and metadata."""

    clip: MotionXClip
    arkit: np.ndarray
    meta: dict


@dataclass
class WorldSummary:
    """What :func:`generate_world` wrote."""

    out_dir: Path
    n_clips: int
    seed: int
    clip_paths: list[Path] = field(default_factory=list)
    seconds: float = 0.0


def clip_streams(rng_or_seed: int | np.random.Generator) -> list[np.random.Generator]:
    """Independent generators: body, persona/style, face noise."""
    if isinstance(rng_or_seed, np.random.Generator):
        seq = np.random.SeedSequence(int(rng_or_seed.integers(2**63)))
    else:
        seq = np.random.SeedSequence(int(rng_or_seed))
    return [np.random.default_rng(s) for s in seq.spawn(3)]


def face_rule_events(causes: dict[str, np.ndarray]) -> list[dict]:
    """Face-rule events for the metadata: impulses as frames, envelopes as intervals > 0.3."""
    events: list[dict] = []
    for c in CAUSES:
        sig = causes[c]
        if c in IMPULSE_CAUSES:
            events += [
                {"cause": c, "frame": int(i), "strength": round(float(sig[i]), 3)}
                for i in np.flatnonzero(sig)
            ]
            continue
        on = np.concatenate([[False], sig > 0.3, [False]])
        edges = np.flatnonzero(np.diff(on.astype(np.int8)))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            events.append(
                {
                    "cause": c,
                    "start": int(a),
                    "end": int(b),
                    "peak": round(float(sig[a:b].max()), 3),
                }
            )
    return events


def clip_parts(rng_or_seed: int | np.random.Generator, n: int, persona: str | Persona | None = None,
               actions: list[str] | None = None) -> tuple:
    """What a synthetic clip's face is made from, drawn in :func:`synth_clip`'s order: ``(body,
    causes, persona, style_rng, noise_rng)`` (the style and noise streams not yet drawn from)."""
    body_rng, style_rng, noise_rng = clip_streams(rng_or_seed)
    body = synth_body(body_rng, n, actions)
    causes = clip_causes(body.root_orient, body.pose_body, body.trans)
    pers = persona if isinstance(persona, Persona) else draw_persona(style_rng, persona)
    return body, causes, pers, style_rng, noise_rng


def synth_clip(
    rng_or_seed: int | np.random.Generator,
    duration_s: float = 10.0,
    persona: str | Persona | None = None,
    actions: list[str] | None = None,
    arkit_map: np.ndarray | None = None,
    name: str = "clip",
    unpredictable: bool = True,
) -> SynthClip:
    """One synthetic clip.

    The body depends only on the body stream of ``rng_or_seed`` (and ``actions``), never on the
    persona, so the same seed with two personas gives the same body and two face styles.

    Parameters
    ----------
    rng_or_seed : seed or generator (a generator is advanced by one draw).
    duration_s : length in seconds (30 fps).
    persona : persona name, a :class:`Persona`, or None (random).
    actions : fixed action sequence (names of :data:`b2f.synth.actions.ACTIONS`), or None (random).
    arkit_map : ``(51, 103)`` ARKit -> FLAME matrix (None: built-in default).
    unpredictable : include the random blinks and noise (False: the noise-floor oracle's face).
    """
    n = int(round(duration_s * FPS))
    if n < 4:
        raise ValueError(f"duration {duration_s} s is too short (at least 4 frames)")
    body, causes, pers, style_rng, noise_rng = clip_parts(rng_or_seed, n, persona, actions)
    arkit = author_face(causes, pers, style_rng, noise_rng, unpredictable)  # (T, 51)
    m = load_arkit_to_flame() if arkit_map is None else arkit_map
    flame = arkit_to_flame(arkit, m)  # (T, 103) = [expr 100, jaw 3]
    clip = MotionXClip(
        root_orient=body.root_orient,
        pose_body=body.pose_body,
        pose_hand=np.zeros((n, 90), np.float32),
        pose_jaw=flame[:, FLAME_EXPR_DIM:FLAME_DIM].astype(np.float32),
        face_expr=flame[:, :EXPR_DIM].astype(np.float32),
        face_shape=np.zeros((n, 100), np.float32),
        trans=body.trans,
        betas=np.zeros((n, 10), np.float32),
        name=name,
    )
    meta = {
        "clip": name,
        "frames": n,
        "fps": FPS,
        "persona": {"name": pers.name, "label": pers.label, "intensity": round(pers.intensity, 4),
                    "asymmetry": round(pers.asymmetry, 4)},
        "actions": [{**a, "speed": round(a["speed"], 4), "amplitude": round(a["amplitude"], 4)} for a in body.actions],
        "events": face_rule_events(causes),
        "generator_version": GENERATOR_VERSION,
    }  # fmt: skip
    return SynthClip(clip=clip, arkit=arkit, meta=meta)


def _atomic_write(path: Path, write) -> None:
    with atomic_open(path) as fh:
        write(fh)


def write_json(path: Path, obj: dict) -> None:
    _atomic_write(path, lambda fh: fh.write((json.dumps(obj, indent=1) + "\n").encode()))


def write_clip_files(world_dir: Path, subset: str, name: str, clip: MotionXClip, arkit: np.ndarray,
                     meta: dict) -> Path:
    """One clip of a world (layout in ``docs/architecture.md``): the Motion-X clip, its ARKit truth,
    its metadata and its emotion label word; returns the clip's path."""
    p = save_clip(clip, world_dir / "motion_data" / "smplx_322" / subset / f"{name}.npy")
    _atomic_write(world_dir / "arkit" / subset / f"{name}.npy", lambda fh: np.save(fh, arkit))
    write_json(world_dir / "meta" / subset / f"{name}.json", meta)
    label = meta["persona"]["label"]
    _atomic_write(world_dir / "texts" / "emotion" / subset / f"{name}.txt", lambda fh: fh.write(f"{label}\n".encode()))
    return p


def generate_world(
    out_dir: str | Path,
    n_clips: int,
    seed: int,
    duration_s: float = 10.0,
    arkit_map_path: str | Path | None = None,
    subset: str = SUBSET,
    overwrite: bool = False,
    progress: bool = True,
) -> WorldSummary:
    """Write ``n_clips`` synthetic clips under ``out_dir`` (layout in ``docs/architecture.md``).

    Clip ``i`` depends only on ``(seed, i, duration_s, map)``: a world of 10 clips is the first
    10 clips of a world of 500 with the same seed.

    Raises
    ------
    FileExistsError : ``out_dir/world.json`` exists and ``overwrite`` is false.
    """
    out = Path(out_dir)
    if n_clips < 1:
        raise ValueError(f"--clips must be at least 1, got {n_clips}")
    if (out / "world.json").exists() and not overwrite:
        raise FileExistsError(
            f"{out}: already holds a synthetic world (world.json); pass --overwrite"
        )
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out}: exists and is not a directory")
    m = load_arkit_to_flame(arkit_map_path)
    t0 = time.perf_counter()
    seqs = np.random.SeedSequence(seed).spawn(n_clips)
    summary = WorldSummary(out_dir=out, n_clips=n_clips, seed=seed)
    clip_names = []
    for i in tqdm(range(n_clips), desc="synth", unit="clip", disable=not progress):
        name = f"clip_{i:05d}"
        sc = synth_clip(np.random.default_rng(seqs[i]), duration_s, arkit_map=m, name=name)
        sc.meta.update({"subset": subset, "world_seed": seed, "index": i})
        summary.clip_paths.append(write_clip_files(out, subset, name, sc.clip, sc.arkit, sc.meta))
        clip_names.append(name)
    _atomic_write(out / "arkit_to_flame.npy", lambda fh: np.save(fh, m))
    world = {
        "generator": "b2f.synth", "generator_version": GENERATOR_VERSION, "toolkit_version": __version__,
        "seed": seed, "clips": n_clips, "duration_s": duration_s, "fps": FPS, "subset": subset,
        "arkit_to_flame": {"source": "builtin-default" if arkit_map_path is None else str(arkit_map_path),
                           "file": "arkit_to_flame.npy", "shape": list(m.shape),
                           "sha256": hashlib.sha256(np.ascontiguousarray(m).tobytes()).hexdigest()},
        "clip_names": clip_names,
    }  # fmt: skip
    write_json(out / "world.json", world)
    summary.seconds = time.perf_counter() - t0
    logger.info("wrote %d clips to %s in %.1f s", n_clips, out, summary.seconds)
    return summary
