"""What both predictions of ``b2f study predict`` share: the model observers' responses and the
sizes the power search tries.

``toolkit.predict`` (pairwise experiments) and ``toolkit.predict_systems`` (tournaments and
appropriateness) both import this module, never each other in both directions.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from analysis.simulate import build_responses
from study.simulate.observer import ObserverSettings
from study.simulate.offline import observer_rows

#: participants per experiment tried for the power search (smallest reaching the target wins)
SIZES: tuple[int, ...] = (4, 6, 8, 10, 12, 16, 20, 24, 32, 40, 48, 64, 80, 96, 128, 160, 200, 256)
TARGET_POWER = 0.8


def observer_responses(package: str | Path, participants: int, *, seed: int = 0,
                       settings: ObserverSettings | None = None,
                       experiments: Sequence[str] | None = None) -> pd.DataFrame:
    """Responses of ``participants`` model observers per experiment (all, or ``experiments``),
    in the response schema (offline: ``study.simulate.offline``)."""
    return build_responses(observer_rows(package, participants, seed=seed, settings=settings,
                                         experiments=experiments))
