"""Stages 1-2 of a build: parse the study file, list the clip pool, assign clips to roles, load and
trim every clip, check the render settings, load the B2F checkpoint and the ARKit converter,
resolve every style reference to an embedding, draw or check the derangements.

Nothing is written except a synthetic world and the import cache (``DIR/.cache/imports``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2f.arkit.converter import ArkitConverter
from b2f.arkit.flame_map import load_arkit_to_flame
from b2f.inference.face_generator import FaceGenerator
from contracts.files import sha256_file
from study.stimuli.clip_plan import ClipPlan, experiment_clips, plan_clips
from study.stimuli.clips import LoadedClip, load_body_clip, synthetic_pool
from study.stimuli.config import StudyConfig
from study.stimuli.derangement import check_derangement, random_derangement
from study.stimuli.face_models import load_models, style_embedding
from study.stimuli.render_settings import render_settings
from study.stimuli.study_file import load_study_config
from study.stimuli.system_faces import SystemSource, prepare_systems

logger = logging.getLogger(__name__)


@dataclass
class BuildInputs:
    """Everything validated in stages 1-2."""

    config: StudyConfig
    plan: ClipPlan
    clips: dict[str, LoadedClip]
    render_config: dict[str, Any]
    generator: FaceGenerator
    converter: ArkitConverter
    checkpoint_sha: str
    converter_sha: str
    styles: dict[str, np.ndarray]  # "study" / "experiment:<name>" -> (192,) embedding
    derangements: dict[str, dict[str, str]]
    derangement_seeds: dict[str, int]
    #: the ``[systems]`` face sources the multi-system experiments use (``study.stimuli.system_faces``)
    systems: dict[str, SystemSource] = field(default_factory=dict)
    #: ``[model] arkit_map`` (51, 103) and its sha256: truth sides' ARKit weights are its exact inverse
    arkit_map: np.ndarray | None = None
    arkit_map_sha: str = ""


def validate_inputs(study_toml_path: str | Path, out_dir: str | Path,
                    generator: FaceGenerator | None = None) -> BuildInputs:
    """Parse, load and check every input.

    ``generator`` is used instead of loading the ``[model] checkpoint`` when given. Raises
    ``ValueError`` / ``FileNotFoundError`` naming the file and the problem.
    """
    config = load_study_config(study_toml_path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"{out_dir}: the output path exists and is not a folder")
    render_config = render_settings(config)
    plan = plan_clips(config, synthetic_pool(config, out_dir))
    needed = {r.id: r for r in (*plan.main, *plan.catch, *plan.instructed, plan.practice)}
    import_cache = out_dir / ".cache" / "imports"
    clips = {cid: load_body_clip(cid, ref.path, config, import_cache) for cid, ref in needed.items()}
    clip_paths = {cid: ref.path for cid, ref in plan.all_clips().items()}
    generator, converter, ckpt_sha, conv_sha = load_models(config, generator)
    styles = {"study": style_embedding(config.style, "[style]", config, clip_paths, generator)}
    for i, exp in enumerate(config.experiments):
        if exp.style is not None:
            styles[f"experiment:{exp.name}"] = style_embedding(
                exp.style, f"[experiments[{i}].style]", config, clip_paths, generator)
    derangements, seeds = _derangements(config, plan, clips)
    systems = {}
    if config.systems:
        systems = prepare_systems(
            config, clips, clip_paths, main_clips=tuple(c.id for c in plan.main), generator=generator,
            checkpoint_sha=ckpt_sha, styles=styles,
            embed=lambda ref, where, gen: style_embedding(ref, where, config, clip_paths, gen))
    arkit_map, map_sha = _arkit_map(config)
    return BuildInputs(config=config, plan=plan, clips=clips, render_config=render_config,
                       generator=generator, converter=converter, checkpoint_sha=ckpt_sha,
                       converter_sha=conv_sha, styles=styles, derangements=derangements,
                       derangement_seeds=seeds, systems=systems, arkit_map=arkit_map, arkit_map_sha=map_sha)


def _arkit_map(config: StudyConfig) -> tuple[np.ndarray | None, str]:
    """``[model] arkit_map`` loaded and checked (``(None, "")`` when not given)."""
    path = config.model.arkit_map
    if path is None:
        return None, ""
    try:
        return load_arkit_to_flame(path), sha256_file(path)
    except (FileNotFoundError, ValueError) as exc:
        raise type(exc)(f"{config.source_path}: [model] arkit_map: {exc}") from None


def _derangements(config: StudyConfig, plan: ClipPlan, clips: dict[str, LoadedClip]
                  ) -> tuple[dict[str, dict[str, str]], dict[str, int]]:
    """Each misaligned experiment's derangement (checked when given, else drawn) and the seeds drawn with."""
    derangements: dict[str, dict[str, str]] = {}
    seeds: dict[str, int] = {}
    for exp in config.experiments:
        if not exp.needs_derangement:
            continue
        ids = experiment_clips(config, exp, plan)
        if exp.derangement is not None:
            try:
                derangements[exp.name] = check_derangement(exp.derangement, ids)
            except ValueError as exc:
                raise ValueError(f"{config.source_path}: experiment {exp.name!r}: {exc}") from None
        else:
            seeds[exp.name] = exp.derangement_seed if exp.derangement_seed is not None else config.seed
            derangements[exp.name] = random_derangement(ids, seeds[exp.name])
        lengths = {clips[c].n_frames for c in ids}
        if len(lengths) > 1:
            logger.info("experiment %s: clips differ in length; misaligned faces are looped or cut",
                        exp.name)
    return derangements, seeds
