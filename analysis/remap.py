"""Re-map A/B answers to the method's side: ``strongly_a`` means ``strongly_method`` when the method
was shown on side A and ``strongly_baseline`` when it was on side B."""

from __future__ import annotations

import pandas as pd

from analysis.schema import RESPONSES
from contracts.responses import CATEGORIES

#: score of each A/B response on the "favours A" scale (strongly_a = +2 ... strongly_b = -2)
A_SCORE: dict[str, int] = dict(zip(RESPONSES, (2, 1, 0, -1, -2), strict=True))
#: score of each method-side category (strongly_method = +2 ... strongly_baseline = -2)
SCORE: dict[str, int] = dict(zip(CATEGORIES, (2, 1, 0, -1, -2), strict=True))
_CATEGORY_OF_SCORE = {v: k for k, v in SCORE.items()}
#: +1 where the method was shown on side A, -1 on side B
METHOD_SIGN: dict[str, int] = {"A": 1, "B": -1}


def method_sign(method_side: pd.Series) -> pd.Series:
    """+1 / -1 per row for ``method_side`` A / B; ``ValueError`` naming an unknown side."""
    sign = method_side.map(METHOD_SIGN)
    if sign.isna().any():
        bad = method_side[sign.isna()].iloc[0]
        raise ValueError(f"unknown method_side {bad!r}; validate the table first")
    return sign


def ensure_remapped(data: pd.DataFrame) -> pd.DataFrame:
    """``data`` itself if it already carries the method-side columns, else :func:`remap_responses`."""
    return data if "score" in data.columns else remap_responses(data)


def remap_responses(data: pd.DataFrame) -> pd.DataFrame:
    """Add the method-side view of each answer.

    Parameters
    ----------
    data : validated responses (:func:`analysis.load.load_responses`).

    Returns
    -------
    A copy with three more columns: ``a_score`` (+2 strongly A ... -2 strongly B), ``score``
    (+2 strongly method ... -2 strongly baseline; ``a_score`` with the sign flipped where
    ``method_side == "B"``) and ``category`` (an ordered categorical of
    :data:`analysis.schema.CATEGORIES`).
    """
    out = data.copy()
    a_score = out["response"].map(A_SCORE)
    if a_score.isna().any():
        bad = out.loc[a_score.isna(), "response"].iloc[0]
        raise ValueError(f"unknown response value {bad!r}; validate the table first")
    sign = method_sign(out["method_side"])
    out["a_score"] = a_score.astype(int)
    out["score"] = (a_score * sign).astype(int)
    out["category"] = pd.Categorical(out["score"].map(_CATEGORY_OF_SCORE),
                                     categories=list(CATEGORIES), ordered=True)
    return out
