"""The validation split of ``b2f train --holdout``: whole groups of clips, never a copy of a training clip.

A clip's group is read from its world's metadata (``world/meta/<subset>/<clip>.json``, written by
``b2f synth``): with ``by="source"`` (the default) every clip made from one captured take — the
take itself and its mirrored and time-rescaled copies (``b2f synth --augment``) — shares the take's
source file, so all of them land on the same side of the split; ``by="cell"`` groups the clips of one
content x style cell (the Bandai labels), ``by="actor"`` the clips of one performer (metadata
``actor`` or ``speaker``). A clip without metadata (a BVH or AMASS file read as it is, a procedural
clip) is its own group. When every clip is its own group the split equals
:func:`b2f.training.dataset.split_clips` of the same seed.

A BEAT2 root's recordings (``<root>/smplxflame_30/<id>.npz``, :mod:`b2f.mocap.beat2`) are grouped by
their id: ``source`` and ``cell`` by recording (every window of a recording together), ``actor`` by
speaker; ``by="split"`` takes the data set's own split instead of a random one (BEAT2's
``train_test_split.csv``: ``val`` and ``test`` held out; :func:`dataset_split`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from b2f.mocap.beat2 import MOTION_DIR, heldout_names, parse_id

#: what ``--holdout-by`` accepts
HOLDOUT_BY = ("source", "cell", "actor", "clip", "split")


def clip_meta(path: Path | None) -> dict | None:
    """The ``b2f synth`` metadata of the Motion-X clip at ``path`` (``.../motion_data/smplx_322/<subset>/<name>.npy``),
    or None when there is none. Raises ``ValueError`` naming the file when it is not JSON."""
    if path is None or len(path.parents) < 4 or path.parents[1].name != "smplx_322":
        return None
    meta = path.parents[3] / "meta" / path.parent.name / f"{path.stem}.json"
    if not meta.is_file():
        return None
    try:
        return json.loads(meta.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{meta}: not valid JSON ({exc.msg})") from None


def group_key(name: str, path: Path | None, by: str) -> str:
    """The group of one clip (see the module docstring).

    Raises ``ValueError`` for an unknown ``by``, or for ``by="actor"`` on a clip whose metadata
    names no performer.
    """
    if by not in HOLDOUT_BY:
        raise ValueError(f"--holdout-by: unknown grouping {by!r}; choose from {', '.join(HOLDOUT_BY)}")
    if by == "clip":
        return name
    if path is not None and path.parent.name == MOTION_DIR:
        ident = parse_id(path.stem)
        return f"speaker:{ident.speaker}" if by == "actor" else f"recording:{ident.recording}"
    if by == "split":
        return name
    meta = clip_meta(path)
    if meta is None:
        if by == "actor":
            raise ValueError(f"{path or name}: --holdout-by actor needs clip metadata naming the actor")
        return name
    source = Path(str(meta["source"])).stem if meta.get("source") else name
    if by == "source":
        return f"source:{source}"
    if by == "cell":
        if meta.get("content") or meta.get("style"):
            return f"cell:{meta.get('content', '')}:{meta.get('style', '')}"
        return f"source:{source}"
    actor = meta.get("actor", meta.get("speaker"))
    if actor is None:
        raise ValueError(f"{path}: --holdout-by actor needs an 'actor' or 'speaker' in the clip's metadata")
    return f"actor:{actor}"


def clip_groups(names: list[str], paths: list[Path | None], by: str = "source") -> list[str]:
    """The group key of every clip, in clip order."""
    paths = paths if paths else [None] * len(names)
    return [group_key(n, p, by) for n, p in zip(names, paths, strict=True)]


def dataset_split(names: list[str], paths: list[Path | None]) -> tuple[list[int], list[int]]:
    """Clip indices ``(train, held out)`` by the data set's own split (``--holdout-by split``): a
    BEAT2 root's ``train_test_split.csv`` (:func:`b2f.mocap.beat2.heldout_names`).

    Raises ``ValueError`` when the clips are not a BEAT2 root's or the root has no split file.
    """
    roots = {p.parents[1] for p in paths if p is not None and p.parent.name == MOTION_DIR}
    if len(roots) != 1 or any(p is None or p.parent.name != MOTION_DIR for p in paths):
        raise ValueError("--holdout-by split needs the clips of one BEAT2 root (<root>/smplxflame_30/*.npz)")
    held = heldout_names(roots.pop(), list(names), by="split")
    return ([i for i, n in enumerate(names) if n not in held], [i for i, n in enumerate(names) if n in held])


def split_groups(groups: list[str], holdout: float, seed: int) -> tuple[list[int], list[int]]:
    """Clip indices ``(train, held out)``: ``round(holdout * G)`` of the ``G`` groups (a seeded
    permutation of the groups in order of first appearance) are held out with all their clips.

    Raises ``ValueError`` for a fraction outside [0, 1).
    """
    if not 0.0 <= holdout < 1.0:
        raise ValueError(f"holdout fraction must be in [0, 1), got {holdout}")
    keys = list(dict.fromkeys(groups))
    order = np.random.default_rng(seed).permutation(len(keys))
    held = {keys[j] for j in order[: int(round(holdout * len(keys)))]}
    train = [i for i, g in enumerate(groups) if g not in held]
    return train, [i for i, g in enumerate(groups) if g in held]
