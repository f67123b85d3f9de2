"""The synthetic world's noise floor: what an oracle that knows every body cause and the persona
exactly — but not the random blinks and noise — scores on a world's clips.

The oracle's face of clip ``i`` is the clip regenerated from the world's recorded seed with
``unpredictable=False`` (:func:`b2f.synth.synth_clip`), so its body, persona and reactions are the
clip's own. Its expression ℓ2 against the clip is the lowest error a model of the body and the
style can reach on that clip; its motion amplitude is the most such a model can move without
inventing blinks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2f.face import EXPR_DIM
from b2f.metrics import amplitude_ratio, l2_error
from b2f.synth.world import synth_clip


@dataclass
class NoiseFloor:
    """Means over the clips: ``l2`` (expression ℓ2 of the oracle) and ``amplitude``."""

    clips: int
    l2: float
    amplitude: float


def oracle_face(world_dir: str | Path, name: str) -> np.ndarray:
    """The oracle's face ``(T, 53)`` of clip ``name`` (``clip_NNNNN``) of a ``b2f synth`` world."""
    root = Path(world_dir)
    world = json.loads((root / "world.json").read_text())
    names = world["clip_names"]
    if name not in names:
        raise ValueError(f"{root / 'world.json'}: no clip named {name!r}")
    seqs = np.random.SeedSequence(world["seed"]).spawn(world["clips"])
    arkit_map = np.load(root / world["arkit_to_flame"]["file"])
    sc = synth_clip(np.random.default_rng(seqs[names.index(name)]), world["duration_s"],
                    arkit_map=arkit_map, name=name, unpredictable=False)
    return np.concatenate([sc.clip.face_expr, sc.clip.pose_jaw], axis=1)


def is_synthetic_world(data_dir: str | Path) -> bool:
    """True for a folder written by ``b2f synth`` (it has ``world.json`` with clip names)."""
    p = Path(data_dir) / "world.json"
    try:
        return p.is_file() and "clip_names" in json.loads(p.read_text())
    except (OSError, ValueError):
        return False


def noise_floor(world_dir: str | Path, names: list[str], faces: list[np.ndarray]) -> NoiseFloor:
    """The oracle's mean expression ℓ2 and amplitude on the given clips (their true faces
    ``(T, 53)`` in ``faces``)."""
    l2, amp = [], []
    for name, gt in zip(names, faces, strict=True):
        o = oracle_face(world_dir, name)[: len(gt)]
        l2.append(l2_error(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
        amp.append(amplitude_ratio(o[:, :EXPR_DIM], gt[:, :EXPR_DIM]))
    return NoiseFloor(len(names), float(np.mean(l2)), float(np.nanmean(amp)))
