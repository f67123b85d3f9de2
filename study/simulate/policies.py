"""Answer policies of a simulated participant: ``policy(trial, question, scale, rng) -> response``.

:func:`always` and :func:`uniform` (and the demo's planted ``mild`` / ``catch_failer``,
``toolkit.demo.crowd``) answer regardless of the videos, for testing the analysis;
``study.simulate.observer.observer`` is a model observer whose answers are caused by the stimuli.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import Any

#: policy(trial, question, scale_values, rng) -> response value
Policy = Callable[[dict[str, Any], str, list[str], random.Random], str]


def always(value: str) -> Policy:
    """A policy that gives the same answer every time."""
    return lambda trial, question, scale, rng: value


def uniform(trial: dict[str, Any], question: str, scale: list[str], rng: random.Random) -> str:
    """A policy that answers uniformly at random."""
    return rng.choice(scale)
