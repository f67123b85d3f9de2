"""A real-body world: captured bodies (BVH, AMASS, Motion-X) with faces authored by the world's rules.

:func:`generate_body_world` reads every body file below a folder (imported on the fly,
:func:`b2f.mocap.load_any_clip`), detects the causes on each body (:mod:`b2f.synth.causes`), picks
the persona from the clip's style label (:data:`BANDAI_PERSONAS`, or a ``[personas]`` TOML) or draws
one, and writes the clip with its authored face in the Motion-X layout of ``b2f synth``. Clips are
split by content and style label into ``OUT/train`` and ``OUT/heldout``, two worlds of their own,
so a model evaluated on ``heldout`` has seen neither its motion content nor its style.
"""

from __future__ import annotations

import json
import logging
import re
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomllib
from tqdm import tqdm

from b2f import __version__
from b2f.arkit.flame_map import FLAME_DIM, FLAME_EXPR_DIM, arkit_to_flame, load_arkit_to_flame
from b2f.mocap.cache import find_motion_files, load_any_clip
from b2f.motion.motionx import MotionXClip, load_clip
from b2f.synth.augment import COPY_LABELS, augmented_clips
from b2f.synth.causes import clip_causes
from b2f.synth.face_rules import (
    PERSONAS,
    Persona,
    author_face,
    draw_persona,
    face_parts,
)
from b2f.synth.world import (
    GENERATOR_VERSION,
    clip_streams,
    face_rule_events,
    write_clip_files,
    write_json,
)
from contracts.face import EXPR_DIM, FPS
from contracts.files import atomic_open

logger = logging.getLogger(__name__)

#: Bandai Namco Research Motiondataset style label -> persona of :data:`b2f.synth.face_rules.PERSONAS`
BANDAI_PERSONAS: dict[str, str] = {
    "normal": "neutral", "happy": "happy", "sad": "sad", "angry": "angry", "proud": "contemptuous",
    "not-confident": "fearful", "masculinity": "neutral", "feminine": "happy", "childish": "surprised",
    "old": "sad", "tired": "sad", "active": "happy", "musical": "happy", "giant": "angry",
    "chimpira": "disgusted",
    # Motiondataset-2's styles not in dataset 1 (the closest dataset-1 label's persona)
    "elderly": "sad", "exhausted": "sad", "masculine": "neutral", "youthful": "surprised",
}  # fmt: skip
#: file stems of the form ``<dataset>_<content>_<style>_<id>`` (Bandai Namco's naming)
DEFAULT_LABEL_PATTERN = r"^[^_]+_(?P<content>[^_]+)_(?P<style>[^_]+)_\d+$"
#: the documented held-out split of ``../shared/mocap/bandai-dataset-1`` (docs/synthetic_world.md)
BANDAI_HOLDOUT_CONTENTS = ("byebye", "dash", "kick")
BANDAI_HOLDOUT_STYLES = ("proud", "childish")
#: the documented held-out split of Motiondataset-2 (docs/synthetic_world.md): seven whole
#: content x style cells, one per style and each of another content, so every content and every
#: style is still trained on in other cells; and 5 % of the takes of every other cell
BANDAI2_HOLDOUT_CELLS = (
    ("walk", "elderly"), ("run", "active"), ("walk-turn-left", "feminine"), ("wave-both-hands", "exhausted"),
    ("wave-right-hand", "masculine"), ("raise-up-both-hands", "youthful"), ("raise-up-left-hand", "normal"),
)
BANDAI2_HOLDOUT_TAKES = 0.05
MIN_FRAMES = 30


@dataclass
class BodyWorldSummary:
    """What :func:`generate_body_world` wrote."""

    out_dir: Path
    train: list[str] = field(default_factory=list)
    heldout: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0


def read_persona_map(path: str | Path | None) -> dict[str, str]:
    """Style label -> persona: :data:`BANDAI_PERSONAS`, or the ``[personas]`` table of a TOML file.

    Raises ``ValueError`` naming the file for an unknown persona or a missing table.
    """
    if path is None:
        return dict(BANDAI_PERSONAS)
    p = Path(path)
    try:
        table = tomllib.loads(p.read_text())["personas"]
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such persona map") from None
    except (tomllib.TOMLDecodeError, KeyError) as exc:
        raise ValueError(f"{p}: not a persona map with a [personas] table ({exc})") from None
    bad = sorted(v for v in table.values() if v not in PERSONAS)
    if bad:
        raise ValueError(f"{p}: [personas]: unknown persona {bad[0]!r}; choose from {', '.join(PERSONAS)}")
    return {str(k): str(v) for k, v in table.items()}


def clip_labels(stem: str, pattern: str = DEFAULT_LABEL_PATTERN) -> tuple[str, str]:
    """``(content, style)`` of a file stem (``("", "")`` when the pattern does not match)."""
    m = re.match(pattern, stem)
    if not m:
        return "", ""
    g = m.groupdict()
    return g.get("content", "") or "", g.get("style", "") or ""


def parse_cells(text: str) -> tuple[tuple[str, str], ...]:
    """``"walk:elderly,run:active"`` -> ``(("walk", "elderly"), ("run", "active"))``.

    Raises ``ValueError`` for an item that is not ``content:style``.
    """
    cells = []
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        content, sep, style = item.partition(":")
        if not sep or not content or not style or ":" in style:
            raise ValueError(f"--holdout-cells: {item!r} is not CONTENT:STYLE")
        cells.append((content, style))
    return tuple(dict.fromkeys(cells))


def held_out_takes(stems: list[str], fraction: float, seed: int,
                   pattern: str = DEFAULT_LABEL_PATTERN) -> set[str]:
    """The takes (file stems) held out from their content x style cell: ``round(fraction * n)``
    of each cell's ``n`` takes (at least one of a cell of two or more when ``fraction > 0``),
    drawn with a generator seeded by the world seed and the cell's name, so a take's fate does not
    depend on the other cells or on the order of the files.

    Raises ``ValueError`` for a fraction outside [0, 1).
    """
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"--holdout-takes must be in [0, 1), got {fraction}")
    cells: dict[tuple[str, str], list[str]] = {}
    for stem in stems:
        cells.setdefault(clip_labels(stem, pattern), []).append(stem)
    out: set[str] = set()
    if fraction == 0.0:
        return out
    for (content, style), members in cells.items():
        members = sorted(members)
        k = int(round(fraction * len(members)))
        k = max(1, k) if len(members) > 1 else 0
        rng = np.random.default_rng([seed, zlib.crc32(f"{content}:{style}".encode())])
        out.update(members[j] for j in rng.permutation(len(members))[:k])
    return out


def holdout_reason(content: str, style: str, stem: str, rule: HoldoutRule) -> str | None:
    """Why a clip is held out (``"content"``, ``"style"``, ``"cell"``, ``"take"``), or None."""
    if content in rule.contents:
        return "content"
    if style in rule.styles:
        return "style"
    if (content, style) in rule.cells:
        return "cell"
    if stem in rule.takes:
        return "take"
    return None


@dataclass(frozen=True)
class HoldoutRule:
    """What a real-body world holds out: whole contents, whole styles, whole content x style cells
    and single takes (file stems). Augmented copies are made of training clips only."""

    contents: tuple[str, ...] = ()
    styles: tuple[str, ...] = ()
    cells: tuple[tuple[str, str], ...] = ()
    takes: frozenset[str] = frozenset()


def body_face(clip: MotionXClip, persona: Persona, style_rng: np.random.Generator,
              noise_rng: np.random.Generator, unpredictable: bool = True) -> tuple[np.ndarray, dict]:
    """The world's ARKit face ``(T, 51)`` of a body and its causes (name -> ``(T,)``)."""
    causes = clip_causes(clip.root_orient, clip.pose_body, clip.trans)
    return author_face(causes, persona, style_rng, noise_rng, unpredictable), causes


def body_streams(seed: int, index: int) -> list[np.random.Generator]:
    """The style and noise generators of clip ``index`` of a body world with ``seed``."""
    return clip_streams(np.random.default_rng(np.random.SeedSequence(seed).spawn(index + 1)[index]))[1:]


def generate_body_world(
    bodies: str | Path,
    out_dir: str | Path,
    seed: int = 0,
    persona_map: str | Path | None = None,
    label_pattern: str = DEFAULT_LABEL_PATTERN,
    holdout_contents: tuple[str, ...] = (),
    holdout_styles: tuple[str, ...] = (),
    arkit_map_path: str | Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
    augment: tuple[str, ...] = (),
    holdout_cells: tuple[tuple[str, str], ...] = (),
    holdout_takes: float = 0.0,
) -> BodyWorldSummary:
    """Write the real-body worlds ``out_dir/train`` and ``out_dir/heldout`` from the bodies below
    ``bodies``. A clip is held out when its content or its style label is in the held-out lists,
    when its ``(content, style)`` cell is in ``holdout_cells``, or when it is one of the
    ``holdout_takes`` fraction of its cell's takes (:func:`held_out_takes`, seeded by ``seed``);
    its metadata records which (``holdout``).
    ``augment`` (names of :data:`b2f.synth.augment.AUGMENTATIONS`) adds mirrored / time-rescaled
    copies of every *training* clip, each its own clip with its face from its own body.

    Raises
    ------
    NotADirectoryError : ``bodies`` is not a folder.
    FileExistsError : ``out_dir`` already holds a body world and ``overwrite`` is false.
    ValueError : no readable body below ``bodies``.
    """
    src, out = Path(bodies), Path(out_dir)
    files = _body_files(src, out, overwrite)
    personas = read_persona_map(persona_map)
    m, t0, summary = load_arkit_to_flame(arkit_map_path), time.perf_counter(), BodyWorldSummary(out_dir=out)
    rule = HoldoutRule(tuple(holdout_contents), tuple(holdout_styles), tuple(holdout_cells),
                       frozenset(held_out_takes([f.stem for f in files], holdout_takes, seed, label_pattern)))
    entries: dict[str, list[dict]] = {"train": [], "heldout": []}
    for i, path in enumerate(tqdm(files, desc="bodies", unit="clip", disable=not progress)):
        clip = _read_body(path, out, summary)
        if clip is None:
            continue
        content, style = clip_labels(path.stem, label_pattern)
        reason = holdout_reason(content, style, path.stem, rule)
        part = "heldout" if reason else "train"
        for label, index, body in _copies(clip, i, len(files), augment if part == "train" else ()):
            name = f"{path.stem}_{label}" if label else path.stem
            _write_body_clip(out / part, body, path, (name, index, label), (content, style, part, reason),
                             personas, m, seed)
            entries[part].append({"name": name, "index": index})
            getattr(summary, part).append(name)
    if not (summary.train or summary.heldout):
        raise ValueError(f"{src}: no readable body ({len(summary.skipped)} bad files)")
    settings = _world_settings(src, seed, persona_map, rule, holdout_takes, augment)
    for part, rows in entries.items():
        if rows:
            _write_world_files(out / part, part, rows, m, settings)
    summary.seconds = time.perf_counter() - t0
    logger.info("wrote %d train + %d held-out clips to %s in %.1f s", len(summary.train), len(summary.heldout),
                out, summary.seconds)
    return summary


def _read_body(path: Path, out: Path, summary: BodyWorldSummary) -> MotionXClip | None:
    """The imported body of ``path`` (cached in the world's ``.cache/imports``), or ``None`` with
    the reason recorded in ``summary.skipped``."""
    try:
        return load_any_clip(path, cache_dir=out / ".cache" / "imports", min_frames=MIN_FRAMES)
    except (ValueError, OSError) as exc:
        logger.warning("skipping %s", exc)
        summary.skipped.append((str(path), str(exc)))
        return None


def _world_settings(src: Path, seed: int, persona_map: str | Path | None, rule: HoldoutRule,
                    holdout_takes: float, augment: tuple[str, ...]) -> dict:
    """The world's settings as ``world.json`` records them."""
    return {
        "kind": "bodies", "seed": seed, "bodies": str(src),
        "persona_map": str(persona_map) if persona_map else "builtin-bandai",
        "holdout_contents": list(rule.contents), "holdout_styles": list(rule.styles),
        "holdout_cells": [f"{c}:{s}" for c, s in rule.cells], "holdout_takes": holdout_takes,
        "augment": list(augment),
    }  # fmt: skip


def _body_files(src: Path, out: Path, overwrite: bool) -> list[Path]:
    """The body files below ``src`` (errors of :func:`generate_body_world`)."""
    if not src.is_dir():
        raise NotADirectoryError(f"{src}: bodies folder not found")
    if any((out / part / "world.json").exists() for part in ("train", "heldout")) and not overwrite:
        raise FileExistsError(f"{out}: already holds a body world (train/ or heldout/world.json); pass --overwrite")
    files = find_motion_files(src)
    if not files:
        raise ValueError(f"{src}: no body files (.bvh, .npz, .npy)")
    return files


def _copies(clip: MotionXClip, index: int, n_files: int, augment: tuple[str, ...]) -> list[tuple[str, int, MotionXClip]]:
    """``(augmentation, world index, body)``: the captured body (augmentation ``""``, index ``index``)
    and its augmented copies, copy ``k`` of :data:`COPY_LABELS` at index ``(k + 1) * n_files + index``
    (the face streams of a clip never depend on which augmentations are on)."""
    return [("", index, clip)] + [(label, (COPY_LABELS.index(label) + 1) * n_files + index, c)
                                  for label, c in augmented_clips(clip, augment, MIN_FRAMES)]


def _write_body_clip(part_dir: Path, clip, path: Path, ident: tuple[str, int, str],
                     labels: tuple[str, str, str, str | None], personas: dict, arkit_map: np.ndarray,
                     seed: int) -> None:
    """Author the face of clip ``ident = (name, index, augmentation)`` from its body and write its
    files below ``part_dir`` (augmentation ``""`` for the captured body itself); ``labels`` =
    ``(content, style, split, why held out or None)``."""
    content, style, part, reason = labels
    name, index, aug = ident
    style_rng, noise_rng = body_streams(seed, index)
    pers = draw_persona(style_rng, personas.get(style))
    arkit, causes = body_face(clip, pers, style_rng, noise_rng)
    flame = arkit_to_flame(arkit, arkit_map)
    clip.face_expr = flame[:, :EXPR_DIM].astype(np.float32)
    clip.pose_jaw = flame[:, FLAME_EXPR_DIM:FLAME_DIM].astype(np.float32)
    clip.name = name
    meta = {
        "clip": name, "frames": clip.n_frames, "fps": FPS, "source": str(path), "index": index,
        "content": content, "style": style, "split": part, "holdout": reason, "augment": aug or None,
        "persona": {"name": pers.name, "label": pers.label, "intensity": round(pers.intensity, 4),
                    "asymmetry": round(pers.asymmetry, 4), "from_label": style in personas},
        "events": face_rule_events(causes), "generator_version": GENERATOR_VERSION, "world_seed": seed,
    }  # fmt: skip
    write_clip_files(part_dir, "captured", name, clip, arkit, meta)


def _write_world_files(part_dir: Path, part: str, rows: list[dict], arkit_map: np.ndarray, settings: dict) -> None:
    """``arkit_to_flame.npy`` and ``world.json`` of one split of a body world."""
    with atomic_open(part_dir / "arkit_to_flame.npy") as fh:
        np.save(fh, arkit_map)
    world = {
        "generator": "b2f.synth.bodies", "generator_version": GENERATOR_VERSION, "toolkit_version": __version__,
        "kind": settings["kind"], "seed": settings["seed"], "clips": len(rows), "fps": FPS, "subset": "captured",
        "split": part, "bodies": settings["bodies"], "persona_map": settings["persona_map"],
        "holdout_contents": settings["holdout_contents"], "holdout_styles": settings["holdout_styles"],
        "holdout_cells": settings["holdout_cells"], "holdout_takes": settings["holdout_takes"],
        "augment": settings["augment"] if part == "train" else [],
        "arkit_to_flame": {"file": "arkit_to_flame.npy", "shape": list(arkit_map.shape)},
        "clip_names": [r["name"] for r in rows], "clip_index": [r["index"] for r in rows],
    }  # fmt: skip
    write_json(part_dir / "world.json", world)


def body_oracle_parts(world_dir: Path, world: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The noise-floor oracle's ARKit parts of clip ``name`` of a body world, each ``(T, 51)``
    before clipping: the persona's style (offsets and drift) and the rules' reactions to the clip's
    own captured body (no blinks or noise)."""
    if name not in world["clip_names"]:
        raise ValueError(f"{world_dir / 'world.json'}: no clip named {name!r}")
    index = world["clip_index"][world["clip_names"].index(name)]
    meta = json.loads((world_dir / "meta" / world["subset"] / f"{name}.json").read_text())
    clip = load_clip(world_dir / "motion_data" / "smplx_322" / world["subset"] / f"{name}.npy")
    style_rng, _ = body_streams(world["seed"], index)
    pers = draw_persona(style_rng, meta["persona"]["name"] if meta["persona"]["from_label"] else None)
    return face_parts(clip_causes(clip.root_orient, clip.pose_body, clip.trans), pers, style_rng)


def body_oracle_face(world_dir: Path, world: dict, name: str, arkit_map: np.ndarray) -> np.ndarray:
    """The noise-floor oracle's face ``(T, 53)`` of clip ``name`` of a body world: the clip's own
    body and persona, the rules' reactions and style drift, no blinks or noise."""
    return oracle_flame(*body_oracle_parts(world_dir, world, name), arkit_map)


def oracle_flame(style: np.ndarray, reactions: np.ndarray, arkit_map: np.ndarray) -> np.ndarray:
    """``(T, 53)`` FLAME face (expression 50 + jaw 3) of ARKit style + reactions ``(T, 51)`` each,
    clipped to [0, 1] as the world's faces are (:func:`b2f.synth.face_rules.author_face`)."""
    flame = arkit_to_flame(np.clip(style + reactions, 0.0, 1.0).astype(np.float32), arkit_map)
    return np.concatenate([flame[:, :EXPR_DIM], flame[:, FLAME_EXPR_DIM:FLAME_DIM]], axis=1)
