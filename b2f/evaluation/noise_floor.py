"""The synthetic world's noise floor: what an oracle that knows every body cause and the persona
exactly — but not the random blinks and noise — scores on a world's clips.

The oracle's face of clip ``i`` is the clip regenerated from the world's recorded seed with
``unpredictable=False`` (:func:`b2f.synth.synth_clip`; for a real-body world, the clip's own
captured body through :func:`b2f.synth.bodies.body_oracle_face`), so its body, persona and
reactions are the clip's own. Its expression ℓ2 against the clip is the lowest error a model of the body and the
style can reach on that clip; its motion amplitude is the most such a model can move without
inventing blinks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2f.evaluation.metrics import amplitude_ratio, l2_error
from b2f.synth.bodies import body_oracle_face
from b2f.synth.world import synth_clip
from contracts.face import EXPR_DIM


@dataclass
class NoiseFloor:
    """Means over the clips: ``l2`` (expression ℓ2 of the oracle) and ``amplitude``."""

    clips: int
    l2: float
    amplitude: float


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


def _oracle_face(w: _WorldSeeds, name: str) -> np.ndarray:
    if w.world.get("kind") == "bodies":  # a real-body world: the clip's own captured body
        return body_oracle_face(w.root, w.world, name, w.arkit_map)
    if name not in w.names:
        raise ValueError(f"{w.root / 'world.json'}: no clip named {name!r}")
    sc = synth_clip(np.random.default_rng(w.seeds[w.names.index(name)]), w.duration_s,
                    arkit_map=w.arkit_map, name=name, unpredictable=False)
    return np.concatenate([sc.clip.face_expr, sc.clip.pose_jaw], axis=1)


def oracle_face(world_dir: str | Path, name: str) -> np.ndarray:
    """The oracle's face ``(T, 53)`` of clip ``name`` of a ``b2f synth`` world."""
    return _oracle_face(_world_seeds(world_dir), name)


def is_synthetic_world(data_dir: str | Path) -> bool:
    """True for a folder written by ``b2f synth`` (it has ``world.json`` with clip names), a
    procedural world or a real-body one (``--bodies``)."""
    p = Path(data_dir) / "world.json"
    try:
        return p.is_file() and "clip_names" in json.loads(p.read_text())
    except (OSError, ValueError):
        return False


def noise_floor(world_dir: str | Path, names: list[str], faces: list[np.ndarray]) -> NoiseFloor:
    """The oracle's mean expression ℓ2 and amplitude on the given clips (their true faces
    ``(T, 53)`` in ``faces``)."""
    world = _world_seeds(world_dir)
    l2, amp = [], []
    for name, gt in zip(names, faces, strict=True):
        o = _oracle_face(world, name)[: len(gt)]
        l2.append(l2_error(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
        amp.append(amplitude_ratio(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
    return NoiseFloor(len(names), float(np.mean(l2)), float(np.nanmean(amp)))
