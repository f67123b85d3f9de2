"""Seeded derangements: every clip gets the face of another clip, never its own.

The ``misaligned`` experiment pairs each body motion with the face B2F generated for a different
body motion (the paper's Experiment 2). The assignment is a derangement — a permutation with no
fixed point — drawn uniformly at random by rejection sampling from a seeded generator, so the same
seed and clip list always give the same pairing on every platform (``random.Random`` with an int
seed is stable across CPython versions).
"""

from __future__ import annotations

import random
from collections.abc import Mapping, Sequence

from study.manifest.model import derangement_problem

#: rejection sampling succeeds with probability ~1/e per draw; this bound is never reached
_MAX_DRAWS = 10_000


def random_derangement(items: Sequence[str], seed: int) -> dict[str, str]:
    """A uniformly random derangement of ``items``: ``{item: partner}``, ``partner != item``.

    Parameters
    ----------
    items : at least two distinct ids (their order matters for reproducibility, not the result's
        validity).
    seed : the generator seed; the same ``(items, seed)`` always gives the same mapping.

    Raises
    ------
    ValueError
        for fewer than two items or duplicate ids (no derangement exists).
    """
    items = list(items)
    if len(items) < 2:
        raise ValueError(f"a derangement needs at least 2 clips, got {len(items)}")
    if len(set(items)) != len(items):
        raise ValueError("a derangement needs distinct clip ids")
    rng = random.Random(int(seed))
    for _ in range(_MAX_DRAWS):
        perm = items[:]
        rng.shuffle(perm)
        if all(a != b for a, b in zip(items, perm, strict=True)):
            return dict(zip(items, perm, strict=True))
    raise AssertionError("rejection sampling of a derangement did not terminate")  # pragma: no cover


def check_derangement(derangement: Mapping[str, str], items: Sequence[str]) -> dict[str, str]:
    """Return ``derangement`` as a dict if it is a fixed-point-free permutation of ``items``.

    Raises
    ------
    ValueError
        naming the problem (a missing or extra clip, a clip used twice, a clip paired with itself).
    """
    problem = derangement_problem(derangement, items)
    if problem:
        raise ValueError(f"derangement: {problem}")
    return dict(derangement)


def cycles(derangement: Mapping[str, str]) -> list[list[str]]:
    """The permutation's cycles, each starting at its smallest id (for display)."""
    seen: set[str] = set()
    out = []
    for start in sorted(derangement):
        if start in seen:
            continue
        cycle, node = [], start
        while node not in seen:
            seen.add(node)
            cycle.append(node)
            node = derangement[node]
        out.append(cycle)
    return out
