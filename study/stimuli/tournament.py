"""The stimuli of the multi-system designs (pure planning, like ``study.stimuli.stimulus_plan``).

* ``tournament``: for every clip of the experiment, every pair of its systems (the study file's
  order: the earlier system is the pair's method side), pair ``<exp>:<clip>:<a>~<b>``, in both
  side orders; a stimulus's ``side_a`` / ``side_b`` are system names and ``baseline`` the
  non-method side's system.
* ``appropriateness``: for every clip and system, the system's face made for this body (method
  side, ``side_* = <system>``) against the same system's face made for the derangement partner's
  body (``baseline = misaligned:<system>``), pair ``<exp>:<clip>:<system>``.

These names are what ``analysis.designs`` reads back from the manifest (docs/manifest.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

from study.manifest.model import MISALIGNED_PREFIX
from study.stimuli.config import ExperimentConfig, StudyConfig
from study.stimuli.stimulus_jobs import SidePlan, StimulusJob, both_orders


def system_side(config: StudyConfig, name: str, clip: str, style: str,
                derangement: dict[str, str] | None) -> SidePlan:
    """The side showing system ``name``'s face on ``clip``'s body (``condition`` = the name)."""
    system = config.systems[name]
    if system.kind == "static":
        return SidePlan(name, clip, None, None)
    if system.kind == "misaligned":
        if derangement is None:
            raise ValueError(f"system {name!r} on {clip!r} needs a derangement")
        return SidePlan(name, clip, derangement[clip], style, system.of)
    return SidePlan(name, clip, clip, style, name)


def plan_design(config: StudyConfig, exp: ExperimentConfig, clips: Sequence[str], style: str,
                derangement: dict[str, str] | None) -> list[StimulusJob]:
    """Every main stimulus of a tournament or appropriateness experiment, both side orders."""
    jobs: list[StimulusJob] = []
    for clip in clips:
        if exp.design == "tournament":
            for a, b in combinations(exp.systems, 2):
                jobs += both_orders(f"{exp.name}:{clip}:{a}~{b}", exp.name, "main", clip,
                                    system_side(config, a, clip, style, derangement),
                                    system_side(config, b, clip, style, derangement))
        elif exp.design == "appropriateness":
            for name in exp.systems:
                jobs += both_orders(f"{exp.name}:{clip}:{name}", exp.name, "main", clip,
                                    system_side(config, name, clip, style, derangement),
                                    system_side(config, MISALIGNED_PREFIX + name, clip, style, derangement))
        else:
            raise ValueError(f"experiment {exp.name!r}: unknown design {exp.design!r}")
    return jobs
