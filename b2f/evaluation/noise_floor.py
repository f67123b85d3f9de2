"""The synthetic world's noise floor: what an oracle that knows every body cause and the persona
exactly — but not the random blinks and noise — scores on a world's clips.

The oracle's face of clip ``i`` is the clip regenerated from the world's recorded seed with
``unpredictable=False`` (:func:`b2f.synth.synth_clip`; for a real-body world, the clip's own
captured body through :func:`b2f.synth.bodies.body_oracle_parts`), so its body, persona and
reactions are the clip's own. Its expression ℓ2 against the clip is the lowest error a model of the body and the
style can reach on that clip; its motion amplitude is the most such a model can move without
inventing blinks.

For the evaluation's other columns the oracle's face temporal std (``face_std``) and its
deranged ℓ2 — clip ``i``'s persona and style drift with the body reactions of clip ``perm[i]`` of
the evaluation's derangement, against clip ``i``'s truth — say how much the rules' face moves and
how much of it the body explains.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2f.evaluation.metrics import amplitude_ratio, l2_error, motion_error, offset_error
from b2f.motion.motionx import FPS
from b2f.synth.bodies import body_oracle_parts, oracle_flame
from b2f.synth.face_rules import face_parts
from b2f.synth.world import clip_parts
from contracts.face import EXPR_DIM


@dataclass
class NoiseFloor:
    """Means over the clips: ``l2`` (expression ℓ2 of the oracle), ``amplitude``, ``face_std`` (the
    oracle's expression temporal std, as the evaluation's ``face_std``) and ``l2_deranged`` (the
    oracle's face made from a deranged clip's body causes with the clip's own persona and style
    drift, against the clip's truth: what the evaluation's deranged column means for the oracle;
    NaN with fewer than two clips or without a derangement); ``l2_offset`` / ``l2_motion`` split
    the oracle's error as the evaluation's columns of those names do."""

    clips: int
    l2: float
    amplitude: float
    face_std: float = float("nan")
    l2_deranged: float = float("nan")
    l2_offset: float = float("nan")
    l2_motion: float = float("nan")


@dataclass
class _WorldSeeds:
    """What regenerating a world's clips needs (read once per world)."""

    root: Path
    world: dict
    names: list[str]
    seeds: list[np.random.SeedSequence]
    duration_s: float
    arkit_map: np.ndarray


def _world_seeds(world_dir: str | Path) -> _WorldSeeds:
    root = Path(world_dir)
    world = json.loads((root / "world.json").read_text())
    seeds = [] if world.get("kind") == "bodies" else np.random.SeedSequence(world["seed"]).spawn(world["clips"])
    return _WorldSeeds(root, world, world["clip_names"], seeds, world.get("duration_s", 0.0),
                       np.load(root / world["arkit_to_flame"]["file"]))


def _oracle_parts(w: _WorldSeeds, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The oracle's ARKit style (persona offsets and drift) and body reactions of clip ``name``,
    each ``(T, 51)`` before clipping: the clip regenerated from the world's seed (procedural) or
    from its own captured body (:func:`b2f.synth.bodies.body_oracle_parts`)."""
    if w.world.get("kind") == "bodies":
        return body_oracle_parts(w.root, w.world, name)
    if name not in w.names:
        raise ValueError(f"{w.root / 'world.json'}: no clip named {name!r}")
    _, causes, persona, style_rng, _ = clip_parts(np.random.default_rng(w.seeds[w.names.index(name)]),
                                                  int(round(w.duration_s * FPS)))
    return face_parts(causes, persona, style_rng)


def _face(w: _WorldSeeds, style: np.ndarray, reactions: np.ndarray) -> np.ndarray:
    return oracle_flame(style, reactions, w.arkit_map)


def oracle_face(world_dir: str | Path, name: str) -> np.ndarray:
    """The oracle's face ``(T, 53)`` of clip ``name`` of a ``b2f synth`` world."""
    w = _world_seeds(world_dir)
    return _face(w, *_oracle_parts(w, name))


def is_synthetic_world(data_dir: str | Path) -> bool:
    """True for a folder written by ``b2f synth`` (it has ``world.json`` with clip names), a
    procedural world or a real-body one (``--bodies``)."""
    p = Path(data_dir) / "world.json"
    try:
        return p.is_file() and "clip_names" in json.loads(p.read_text())
    except (OSError, ValueError):
        return False


def noise_floor(world_dir: str | Path, names: list[str], faces: list[np.ndarray],
                perm: np.ndarray | None = None) -> NoiseFloor:
    """The oracle's means on the given clips (their true faces ``(T, 53)`` in ``faces``); with a
    derangement ``perm`` (as :func:`b2f.evaluation.evaluate.derangement`) also its deranged ℓ2:
    clip ``i``'s style with clip ``perm[i]``'s body reactions, against clip ``i``'s truth."""
    world = _world_seeds(world_dir)
    parts = [_oracle_parts(world, name) for name in names]
    l2, amp, fstd, l2d, off, mot = [], [], [], [], [], []
    for i, gt in enumerate(faces):
        style, react = parts[i]
        o = _face(world, style, react)[: len(gt)]
        l2.append(l2_error(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
        off.append(offset_error(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
        mot.append(motion_error(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
        amp.append(amplitude_ratio(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
        fstd.append(float(o[:, :EXPR_DIM].std(0).mean()))
        if perm is not None:
            other = parts[perm[i]][1]
            n = min(len(gt), len(style), len(other))
            od = _face(world, style[:n], other[:n])
            l2d.append(l2_error(od[:, :EXPR_DIM], gt[:n, :EXPR_DIM]))
    return NoiseFloor(len(names), float(np.mean(l2)), float(np.nanmean(amp)), float(np.mean(fstd)),
                      float(np.mean(l2d)) if l2d else float("nan"), float(np.mean(off)), float(np.mean(mot)))
