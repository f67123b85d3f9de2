"""The planned videos: a side (a condition on a body clip) and a stimulus job (two sides in
one side order); ``study.stimuli.stimulus_plan`` and ``study.stimuli.tournament`` make them."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SidePlan:
    """One side: ``condition`` on ``clip``'s body; ``face_clip`` is whose body drove the face."""

    condition: str
    clip: str
    face_clip: str | None
    style: str | None
    #: the ``[systems]`` face source that makes the face (multi-system designs; None = the
    #: ``[model]`` checkpoint, or the neutral face when ``face_clip`` is None)
    system: str | None = None


@dataclass(frozen=True)
class StimulusJob:
    """One video to exist in the package (side A on the left, side B on the right)."""

    pair: str
    experiment: str | None
    kind: str  # main | catch | instructed | practice
    clip: str
    side_a: SidePlan
    side_b: SidePlan
    method_side: str
    baseline: str
    instruction: str | None = None
    expected: dict[str, str] | None = None


def side(condition: str, clip: str, style: str, derangement: dict[str, str] | None) -> SidePlan:
    """The side plan of ``condition`` on ``clip`` (``derangement`` needed for ``misaligned``)."""
    if condition == "aligned":
        return SidePlan("aligned", clip, clip, style)
    if condition == "misaligned":
        if derangement is None:
            raise ValueError(f"condition 'misaligned' on {clip!r} needs a derangement")
        return SidePlan("misaligned", clip, derangement[clip], style)
    if condition in ("static", "step"):
        return SidePlan(condition, clip, None, None)
    raise ValueError(f"unknown condition {condition!r}")


def both_orders(pair: str, experiment: str | None, kind: str, clip: str, method: SidePlan,
                baseline: SidePlan, **extra) -> list[StimulusJob]:
    """The pair with the method on side A and on side B."""
    return [
        StimulusJob(pair, experiment, kind, clip, method, baseline, "A", baseline.condition, **extra),
        StimulusJob(pair, experiment, kind, clip, baseline, method, "B", baseline.condition, **extra),
    ]
