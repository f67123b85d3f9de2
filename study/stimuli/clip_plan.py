"""Which clip plays which role: the pool resolved into main, catch, instructed and practice clips."""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path

from b2f.mocap.cache import find_motion_files
from study.stimuli.config import CLIP_SUFFIXES, ClipRef, ExperimentConfig, StudyConfig, StyleRef
from study.stimuli.systems import pairs_per_clip


@dataclass(frozen=True)
class ClipPlan:
    """The clips of each role, resolved from the pool (ids unique across the study)."""

    main: tuple[ClipRef, ...]
    catch: tuple[ClipRef, ...]
    instructed: tuple[ClipRef, ...]
    practice: ClipRef
    pool: tuple[ClipRef, ...]

    def all_clips(self) -> dict[str, ClipRef]:
        out: dict[str, ClipRef] = {}
        for ref in (*self.pool, *self.main, *self.catch, *self.instructed, self.practice):
            out.setdefault(ref.id, ref)
        return out


def list_clip_dir(directory: Path) -> tuple[ClipRef, ...]:
    """Every clip file under ``directory``, sorted by relative path; ids are the file stems.

    A clip's captured-face side-car (``<stem>.capture.npz``) rides with its clip, not as a clip;
    a BEAT2 root's recordings are found in its ``smplxflame_30/``."""
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory}: clip folder not found")
    files = find_motion_files(directory)  # the loaders' own scan: hidden files and side-cars skipped
    if not files:
        raise ValueError(f"{directory}: no clip files ({', '.join(CLIP_SUFFIXES)}) in this folder")
    return tuple(ClipRef(p.stem, p) for p in files)


def plan_clips(config: StudyConfig, pool: tuple[ClipRef, ...] | None = None) -> ClipPlan:
    """Assign pool clips to roles: main first, then catch, instructed and practice.

    ``pool`` overrides the configured pool (the builder passes the synthetic world's clips).
    """
    src = config.source_path
    if pool is None:
        pool = config.clips.pool if config.clips.directory is None else list_clip_dir(config.clips.directory)
    pool = tuple(pool)
    ids = [c.id for c in pool]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"{src}: [clips]: clip id {dup[0]!r} occurs twice in the pool; give the "
                         "clips explicit ids with paths = [{path = ..., id = ...}]")
    if config.clips.select == "random":
        order = list(pool)
        random.Random(config.seed).shuffle(order)
        pool = tuple(order)
    rest = list(pool)

    def take(n: int, role: str) -> tuple[ClipRef, ...]:
        if n > len(rest):
            raise ValueError(f"{src}: [clips]: the pool has {len(pool)} clips, too few for "
                             f"{config.clips.main} main clips plus {role}")
        got = tuple(rest[:n])
        del rest[:n]
        return got

    main = take(config.clips.main, "no others")
    catch = config.catch.paths or take(config.catch.count, f"{config.catch.count} catch clips")
    instructed: tuple[ClipRef, ...] = ()
    if config.instructed.enabled:
        instructed = config.instructed.paths or take(config.instructed.count,
                                                     f"{config.instructed.count} instructed clips")
    if config.practice.path is not None:
        practice = config.practice.path
    elif rest:
        practice = rest[0]
    else:
        practice = (catch or main)[0]
    plan = ClipPlan(main=main, catch=catch, instructed=instructed, practice=practice, pool=pool)
    _check_plan(config, plan)
    return plan


def _check_plan(config: StudyConfig, plan: ClipPlan) -> None:
    """Clip ids name one file each across all roles; catches use clips of their own; every
    experiment has enough main clips; every style ``clip_id`` is known."""
    src = config.source_path
    by_id: dict[str, Path] = {}
    for ref in (*plan.main, *plan.catch, *plan.instructed, plan.practice):
        if by_id.setdefault(ref.id, ref.path) != ref.path:
            raise ValueError(f"{src}: clip id {ref.id!r} names two files ({by_id[ref.id]} and {ref.path})")
    main_ids = {c.id for c in plan.main}
    for role, refs in (("[catch] clips", plan.catch), ("[instructed] clips", plan.instructed)):
        clash = [c.id for c in refs if c.id in main_ids]
        if clash:
            raise ValueError(f"{src}: {role}: {clash[0]!r} is also a main clip (catch trials use clips of their own)")
    for exp in config.experiments:
        _check_experiment_clips(config, exp, main_ids)
    known = {c.id for c in plan.pool} | set(by_id)
    for where, ref in style_refs(config):
        if ref.clip_id is not None and ref.clip_id not in known:
            raise ValueError(f"{src}: {where} clip_id: no clip {ref.clip_id!r} in the pool")


def _check_experiment_clips(config: StudyConfig, exp: ExperimentConfig, main_ids: set[str]) -> None:
    src = config.source_path
    clips = exp.clips if exp.clips is not None else tuple(sorted(main_ids))
    unknown = [c for c in clips if c not in main_ids]
    if unknown:
        raise ValueError(f"{src}: experiment {exp.name!r}: clips: {unknown[0]!r} is not a main clip "
                         f"(main clips: {', '.join(sorted(main_ids))})")
    if exp.design != "pairwise":  # a tournament / appropriateness has several pairs per clip
        if len(clips) * pairs_per_clip(exp) < config.presentation.main_trials:
            raise ValueError(f"{src}: experiment {exp.name!r}: {len(clips) * pairs_per_clip(exp)} pairs "
                             f"but [presentation] main_trials = {config.presentation.main_trials}")
    elif len(clips) < config.presentation.main_trials:
        raise ValueError(f"{src}: experiment {exp.name!r}: {len(clips)} clips but "
                         f"[presentation] main_trials = {config.presentation.main_trials}")
    if exp.needs_derangement and len(clips) < 2:
        raise ValueError(f"{src}: experiment {exp.name!r}: a derangement needs at least 2 clips")


def style_refs(config: StudyConfig) -> list[tuple[str, StyleRef]]:
    """Every leaf style reference of the study (``(table name, ref)``), interpolations expanded."""
    out: list[tuple[str, StyleRef]] = []

    def walk(where: str, ref: StyleRef) -> None:
        if ref.kind == "interpolate":
            walk(f"{where[:-1]}.interpolate.a]", ref.a)
            walk(f"{where[:-1]}.interpolate.b]", ref.b)
        else:
            out.append((where, ref))

    walk("[style]", config.style)
    for i, exp in enumerate(config.experiments):
        if exp.style is not None:
            walk(f"[experiments[{i}].style]", exp.style)
    return out


def experiment_clips(config: StudyConfig, exp: ExperimentConfig, plan: ClipPlan) -> tuple[str, ...]:
    """The clip ids of one experiment (its own list, or all main clips)."""
    return exp.clips if exp.clips is not None else tuple(c.id for c in plan.main)
