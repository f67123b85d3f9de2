"""The study file's face sources (``[systems.NAME]``) and its multi-system experiments.

``[systems.NAME]`` names a face source: ``checkpoint = "default"`` or a path (a B2F checkpoint),
``kind = "ridge"`` with ``world = "DIR"`` (the linear anchor fit on that world's clips),
``kind = "static"`` (the neutral face), ``kind = "truth"`` (the clip's own face) or
``kind = "misaligned"`` with ``of = "NAME"`` (also written ``NAME = "misaligned:<system>"``, or
used directly in an experiment's ``systems`` list). ``[[experiments]] design = "tournament"``
compares every pair of its ``systems`` on every clip; ``design = "appropriateness"`` shows each
system's face made for the body against its face made for the derangement partner's body
(``misaligned:<system>``). Parsing only: faces are made by ``study.stimuli.system_faces``, the
stimuli planned by ``study.stimuli.tournament``. Errors name the file, the table and the key.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from b2f.model.embedded import EMBEDDED_B2F
from study.manifest.fields import Table
from study.manifest.model import MISALIGNED_PREFIX
from study.stimuli.config import ExperimentConfig, SystemConfig
from study.stimuli.parse_style import parse_style
from study.stimuli.toml_values import clip_ids, clip_pairs, default_or_path, ident, resolve_path

#: ``[systems.NAME] kind`` values
SYSTEM_KINDS: tuple[str, ...] = ("checkpoint", "ridge", "static", "truth", "misaligned")
#: multi-system experiment designs (``[[experiments]] design``)
DESIGNS: tuple[str, ...] = ("tournament", "appropriateness")
#: the manifest's experiment-level ``method`` / ``baseline`` of each design (the sides' systems
#: are in the stimuli; docs/manifest.md)
DESIGN_CONDITIONS: dict[str, tuple[str, str]] = {
    "tournament": ("systems", "systems"),
    "appropriateness": ("aligned", "misaligned"),
}


def parse_system(t: Table, name: str) -> SystemConfig:
    """One ``[systems.NAME]`` table."""
    kind = t.get("kind", str, default="checkpoint")
    if kind not in SYSTEM_KINDS:
        raise t.error(f"unknown kind {kind!r} (known: {', '.join(SYSTEM_KINDS)})", "kind")
    allowed = {"checkpoint": {"checkpoint"}, "ridge": {"world"}, "misaligned": {"of"}}.get(kind, set())
    for key in sorted(set(t.data) - {"kind"} - allowed):
        raise t.error(f"not a key of a {kind!r} system (its keys: {', '.join(['kind', *sorted(allowed)])})", key)
    if kind == "checkpoint":
        system = SystemConfig(name, kind, checkpoint=default_or_path(t, "checkpoint", EMBEDDED_B2F))
    elif kind == "ridge":
        system = SystemConfig(name, kind, world=resolve_path(t, "world", t.get("world", str)))
    elif kind == "misaligned":
        system = SystemConfig(name, kind, of=ident(t, "of", t.get("of", str)))
    else:
        system = SystemConfig(name, kind)
    t.done()
    return system


def parse_systems(t: Table | None) -> dict[str, SystemConfig]:
    """``[systems]``: a table per system (or ``NAME = "misaligned:<system>"``), checked against
    each other (a misaligned system's ``of`` is a system that makes faces from bodies)."""
    if t is None:
        return {}
    out: dict[str, SystemConfig] = {}
    for name in list(t.data):
        ident(t, name, name)
        if isinstance(t.data[name], str):
            value = t.get(name, str)
            if not value.startswith(MISALIGNED_PREFIX):
                raise t.error(f"expected a table or \"misaligned:<system>\", got {value!r}", name)
            out[name] = SystemConfig(name, "misaligned", of=value[len(MISALIGNED_PREFIX):])
        else:
            out[name] = parse_system(t.sub(name, required=True), name)
    t.done()
    for name, system in out.items():
        if system.kind == "misaligned":
            where = f"[systems.{name}] of" if isinstance(t.data[name], dict) else f"[systems] {name}"
            _check_source(out, system.of, lambda problem, w=where: ValueError(f"{t.source}: {w}: {problem}"))
    return out


def _check_source(systems: dict[str, SystemConfig], of: str | None, fail: Callable[[str], Exception]) -> None:
    """``of`` must name a system whose face depends on the body (checkpoint, ridge, truth)."""
    if of not in systems:
        raise fail(f"no system {of!r} (defined: {', '.join(systems) or 'none'})")
    if systems[of].kind in ("static", "misaligned"):
        raise fail(f"system {of!r} is {systems[of].kind}: its face does not depend on the body, "
                   "so it has no misaligned version")


def parse_design_experiment(t: Table, index: int) -> ExperimentConfig:
    """An ``[[experiments]]`` table with ``design = "tournament"`` or ``"appropriateness"``."""
    design = t.get("design", str)
    if design not in DESIGNS:
        raise t.error(f"unknown design {design!r} (known: {', '.join(DESIGNS)}; or leave it out and "
                      "give preset = ... or method = ... and baseline = ...)", "design")
    for key in ("preset", "method", "baseline"):
        if t.has(key):
            raise t.error(f"a {design} compares its systems; remove {key!r} (or the design)", key)
    systems = t.get("systems", list)
    least = 2 if design == "tournament" else 1
    if (len(systems) < least or not all(isinstance(s, str) and s for s in systems)
            or len(set(systems)) != len(systems)):
        raise t.error(f"expected a list of at least {least} distinct system names", "systems")
    name = ident(t, "name", t.get("name", str, default=design))
    clips = clip_ids(t)
    der = clip_pairs(t)
    style_t = t.sub("style")
    style = parse_style(style_t) if style_t is not None else None
    der_seed = t.get("derangement_seed", int, default=None)
    t.done()
    method, baseline = DESIGN_CONDITIONS[design]
    return ExperimentConfig(name=name, preset=None, method=method, baseline=baseline, clips=clips,
                            derangement=der, derangement_seed=der_seed, style=style, design=design,
                            systems=tuple(systems))


def resolve_experiment_systems(experiments: tuple[ExperimentConfig, ...],
                               systems: dict[str, SystemConfig], path: Path
                               ) -> tuple[tuple[ExperimentConfig, ...], dict[str, SystemConfig]]:
    """Check every multi-system experiment's ``systems`` against ``[systems]``; add the
    ``misaligned:<system>`` sources they use; mark the experiments that need a derangement."""
    systems = dict(systems)
    out = []
    for i, exp in enumerate(experiments):
        if exp.design == "pairwise":
            out.append(exp)
            continue

        def fail(problem: str, key: str = "systems", i: int = i) -> ValueError:
            return ValueError(f"{path}: [experiments[{i}]] {key}: {problem}")

        for name in exp.systems:
            if name.startswith(MISALIGNED_PREFIX):
                of = name[len(MISALIGNED_PREFIX):]
                _check_source(systems, of, lambda p, n=name: fail(f"{n!r}: {p}"))
                systems.setdefault(name, SystemConfig(name, "misaligned", of=of))
            elif name not in systems:
                raise fail(f"unknown system {name!r} (defined in [systems]: {', '.join(systems) or 'none'})")
        if exp.design == "appropriateness":
            for name in exp.systems:
                if systems[name].kind in ("static", "misaligned"):
                    raise fail(f"system {name!r} is {systems[name].kind}: its face does not depend on "
                               "the body, so matched and mismatched would look the same")
                mismatched = MISALIGNED_PREFIX + name
                systems.setdefault(mismatched, SystemConfig(mismatched, "misaligned", of=name))
        deranged = exp.design == "appropriateness" or any(systems[s].kind == "misaligned" for s in exp.systems)
        if not deranged and (exp.derangement is not None or exp.derangement_seed is not None):
            raise fail("a derangement only applies to experiments with a misaligned face",
                       "derangement" if exp.derangement is not None else "derangement_seed")
        out.append(replace(exp, derange=deranged))
    return tuple(out), systems


def manifest_design(exp: ExperimentConfig) -> dict[str, Any]:
    """The manifest experiment's ``design`` and ``systems`` keys (none for a pairwise one)."""
    if exp.design == "pairwise":
        return {}
    return {"design": exp.design, "systems": list(exp.systems)}


def pairs_per_clip(exp: ExperimentConfig) -> int:
    """Main pairs per clip: every pair of systems (tournament), one per system (appropriateness)."""
    k = len(exp.systems)
    return k * (k - 1) // 2 if exp.design == "tournament" else (k if exp.design == "appropriateness" else 1)
