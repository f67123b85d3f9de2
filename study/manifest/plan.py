"""The seeded trial plan of one participant: a contract of the study package.

The HIT server draws it for every participant it allocates (``study.server.enrol``) and the
offline model observers draw the same plan (``study.simulate.offline``); both read it from here,
below either of them. Standard library and the manifest's records only.

Given the presentation rules, the experiment, its stimuli and the participant's recorded seed the
plan is a pure function:
which main pairs (``presentation.main_trials`` of the experiment's main pairs), which catch pairs
(``presentation.catch_trials`` of the catch/instructed pairs shared or owned by the experiment), the
order, the catch positions (never the first trial) and the side the method appears on (balanced:
half A, half B, shuffled), realised by choosing the stimulus of the pair with that ``method_side``.
In a multi-system experiment (``design`` ``tournament`` or ``appropriateness``) the main pairs are
a balanced subset: drawn round-robin over the pairs of systems compared, so every participant sees
each comparison equally often (within one) on different clips.
"""

from __future__ import annotations

import hashlib
import random
from collections.abc import Iterable
from dataclasses import asdict, dataclass

from study.manifest.model import Experiment, Presentation, Stimulus


@dataclass(frozen=True)
class Trial:
    position: int  # 1-based presentation position
    kind: str  # main | catch | instructed
    stimulus: str  # stimulus id (its video is the chosen side order)
    pair: str
    clip: str
    method_side: str
    baseline: str

    def to_dict(self) -> dict:
        return asdict(self)


def participant_seed(presentation_seed: int, participant_id: str) -> int:
    """Derive a participant's plan seed (recorded with the participant)."""
    digest = hashlib.sha256(f"{presentation_seed}:{participant_id}".encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF


def _pairs(stimuli: list[Stimulus], experiment: str, kinds: tuple[str, ...],
           shared: bool) -> dict[str, dict[str, Stimulus]]:
    """``pair -> {method_side: stimulus}`` of the experiment (and the shared ones if ``shared``)."""
    owners = (experiment, None) if shared else (experiment,)
    pairs: dict[str, dict[str, Stimulus]] = {}
    for stim in stimuli:
        if stim.kind in kinds and stim.experiment in owners:
            pairs.setdefault(stim.pair, {})[stim.method_side] = stim
    return dict(sorted(pairs.items()))


def _sides(rng: random.Random, n: int, randomize: bool) -> list[str]:
    if not randomize:
        return ["A"] * n
    sides = (["A", "B"] * ((n + 1) // 2))[:n]
    rng.shuffle(sides)
    return sides


def balanced_subset(rng: random.Random, mains: dict[str, dict[str, Stimulus]], n: int) -> list[str]:
    """``n`` main pairs drawn round-robin over their comparisons (the unordered pair of conditions
    shown side by side), in a random order of comparisons and of clips within each."""
    groups: dict[tuple[str, str], list[str]] = {}
    for key, sides in mains.items():
        stim = next(iter(sides.values()))
        groups.setdefault(tuple(sorted((stim.side_a, stim.side_b))), []).append(key)
    order = sorted(groups)
    rng.shuffle(order)
    for comparison in order:
        rng.shuffle(groups[comparison])
    picked: list[str] = []
    while len(picked) < n:
        for comparison in order:
            if groups[comparison] and len(picked) < n:
                picked.append(groups[comparison].pop())
    return picked


def _main_keys(rng: random.Random, pres: Presentation, experiment: Experiment,
               mains: dict[str, dict[str, Stimulus]]) -> list[str]:
    if experiment.design in ("tournament", "appropriateness"):
        keys = balanced_subset(rng, mains, pres.main_trials)
        return rng.sample(keys, len(keys)) if pres.randomize_order else sorted(keys)
    keys = list(mains)
    return rng.sample(keys, pres.main_trials) if pres.randomize_order else keys[: pres.main_trials]


def make_plan(pres: Presentation, experiment: Experiment, stimuli: Iterable[Stimulus],
              seed: int) -> list[Trial]:
    """Draw the trial plan; the same ``(pres, experiment, stimuli, seed)`` always gives the same plan.

    Parameters
    ----------
    pres : the manifest's ``study.presentation``.
    experiment : the participant's experiment (``Manifest.experiment(name)``).
    stimuli : every stimulus of the package (the experiment's own and the shared catches are used).
    seed : the participant's plan seed (:func:`participant_seed`).

    Raises
    ------
    ValueError : the experiment has fewer main or catch pairs than the presentation asks for.
    """
    stimuli = list(stimuli)
    rng = random.Random(seed)
    mains = _pairs(stimuli, experiment.name, ("main",), shared=False)
    catches = _pairs(stimuli, experiment.name, ("catch", "instructed"), shared=True)
    if len(mains) < pres.main_trials:
        raise ValueError(f"experiment {experiment.name!r} has {len(mains)} main pairs, "
                         f"presentation asks for {pres.main_trials}")
    if len(catches) < pres.catch_trials:
        raise ValueError(f"experiment {experiment.name!r} has {len(catches)} catch pairs, "
                         f"presentation asks for {pres.catch_trials}")
    main_keys = _main_keys(rng, pres, experiment, mains)
    catch_keys = rng.sample(list(catches), pres.catch_trials)
    n = pres.main_trials + pres.catch_trials
    if pres.randomize_order:
        catch_positions = sorted(rng.sample(range(2, n + 1), pres.catch_trials)) if n > 1 else []
    else:  # evenly spaced, never first
        step = n / (pres.catch_trials + 1) if pres.catch_trials else 0
        catch_positions = [max(2, round(step * (i + 1)) + 1) for i in range(pres.catch_trials)]
    main_sides = _sides(rng, len(main_keys), pres.randomize_sides)
    catch_sides = _sides(rng, len(catch_keys), pres.randomize_sides)
    trials: list[Trial] = []
    mi = ci = 0
    for pos in range(1, n + 1):
        if ci < len(catch_keys) and pos == catch_positions[ci]:
            stim = catches[catch_keys[ci]][catch_sides[ci]]
            ci += 1
        else:
            stim = mains[main_keys[mi]][main_sides[mi]]
            mi += 1
        trials.append(Trial(pos, stim.kind, stim.id, stim.pair, stim.clip, stim.method_side, stim.baseline))
    return trials
