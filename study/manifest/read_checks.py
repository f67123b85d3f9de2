"""Cross-reference checks of a read manifest: pairs in both side orders, enough pairs for one
participant's plan, multi-system designs showing their systems."""

from __future__ import annotations

from study.manifest.fields import Fields
from study.manifest.model import MISALIGNED_PREFIX, Experiment, Presentation, Stimulus


def check_pairs(top: Fields, stimuli: list[Stimulus]) -> None:
    """Every pair exactly once in each side order, with the same clip, kind and conditions."""
    by_pair: dict[str, list[Stimulus]] = {}
    for stim in stimuli:
        by_pair.setdefault(stim.pair, []).append(stim)
    for pair, members in by_pair.items():
        where = f"stimuli (pair {pair!r})"
        sides = sorted(m.method_side for m in members)
        if sides != ["A", "B"]:
            raise top.error(f"expected one stimulus with method_side A and one with B, got {sides}", where)
        a, b = members
        if (a.clip, a.kind, a.experiment, a.baseline) != (b.clip, b.kind, b.experiment, b.baseline):
            raise top.error("the two side orders differ in clip, kind, experiment or baseline", where)
        if (a.side_a, a.side_b) != (b.side_b, b.side_a):
            raise top.error("the two side orders must swap side_a and side_b", where)


def check_presentation_fits(top: Fields, p: Presentation, experiments: list[Experiment],
                            stimuli: list[Stimulus]) -> None:
    """Each experiment must have enough distinct pairs for one participant's plan."""
    for exp in experiments:
        for kind, need in (("main", p.main_trials), ("catch", p.catch_trials),
                           ("instructed", p.instructed_trials)):
            have = len({s.pair for s in stimuli if s.kind == kind
                        and (s.experiment == exp.name or s.experiment is None)})
            if have < need:
                raise top.error(f"experiment {exp.name!r} has {have} {kind} pairs but a participant "
                                f"sees {need}", "study.presentation")


def check_design_sides(top: Fields, experiments: list[Experiment], stimuli: list[Stimulus]) -> None:
    """Every main stimulus of a tournament shows two of its systems; of an appropriateness
    experiment, a system (method side) against ``misaligned:<that system>``."""
    designs = {e.name: e for e in experiments if e.design in ("tournament", "appropriateness")}
    for i, stim in enumerate(stimuli):
        exp = designs.get(stim.experiment)
        if exp is None or stim.kind != "main":
            continue
        method = stim.side_a if stim.method_side == "A" else stim.side_b
        systems = exp.systems or []
        if exp.design == "tournament":
            bad = [s for s in (stim.side_a, stim.side_b) if s not in systems]
            if bad or stim.side_a == stim.side_b:
                raise top.error(f"side {(bad[0] if bad else stim.side_a)!r} is not one of the two "
                                f"systems of tournament {exp.name!r} ({', '.join(systems)})", f"stimuli[{i}]")
        elif method not in systems or stim.baseline != MISALIGNED_PREFIX + method:
            raise top.error(f"an appropriateness stimulus shows a system of {exp.name!r} against "
                            f"misaligned:<that system>, got {method!r} vs {stim.baseline!r}", f"stimuli[{i}]")
