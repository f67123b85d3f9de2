"""Preference distributions per experiment x question, with cluster-bootstrap CIs."""

from __future__ import annotations

import zlib
from collections.abc import Callable

import numpy as np
import pandas as pd

from analysis.remap import ensure_remapped
from contracts.responses import CATEGORIES

GROUP = ["experiment", "question"]


def main_answers(data: pd.DataFrame) -> pd.DataFrame:
    """The main-trial answers, re-mapped to the method's side (see :func:`remap_responses`)."""
    return ensure_remapped(data[data["kind"] == "main"]).reset_index(drop=True)


def group_seed(seed: int, *keys: str) -> np.random.Generator:
    """A generator seeded from ``seed`` and the group's names: stable whatever the group order."""
    return np.random.default_rng([seed, zlib.crc32("\x1f".join(map(str, keys)).encode())])


def preference_table(data: pd.DataFrame) -> pd.DataFrame:
    """Counts and percentages of each method-side category.

    Parameters
    ----------
    data : validated responses (only ``kind == "main"`` rows are counted).

    Returns
    -------
    DataFrame ``experiment, question, category, count, percent``: all five categories for every
    experiment x question (zeros included), ``percent`` of that group's answers (0-100).
    """
    main = main_answers(data)
    counts = (main.groupby(GROUP + ["category"], observed=False, sort=False).size()
              .rename("count").reset_index())
    present = main[GROUP].drop_duplicates()
    counts = counts.merge(present, on=GROUP)  # drop experiment x question pairs never asked
    totals = counts.groupby(GROUP)["count"].transform("sum")
    counts["percent"] = 100.0 * counts["count"] / totals
    counts["category"] = counts["category"].astype(str)
    # Experiments and questions in order of first appearance, categories in scale order.
    ranks = {col: {v: i for i, v in enumerate(dict.fromkeys(main[col]))} for col in GROUP}
    keys = pd.DataFrame({col: counts[col].map(ranks[col]) for col in GROUP})
    keys["category"] = counts["category"].map({c: i for i, c in enumerate(CATEGORIES)})
    counts = counts.loc[keys.sort_values(list(keys.columns), kind="stable").index]
    return counts.reset_index(drop=True)


def cluster_bootstrap(per_cluster: np.ndarray, statistic: Callable[[np.ndarray], np.ndarray],
                      n_boot: int, rng: np.random.Generator, ci: float = 0.95
                      ) -> tuple[float, float]:
    """Percentile CI of ``statistic`` when whole clusters (participants) are resampled.

    Parameters
    ----------
    per_cluster : (G, K) per-cluster sums (e.g. answers for the method, for the baseline, all).
    statistic : maps (B, K) resampled totals to (B,) statistic values.
    n_boot : number of resamples B.
    """
    g = per_cluster.shape[0]
    if g == 0 or n_boot <= 0:
        return float("nan"), float("nan")
    idx = rng.integers(0, g, size=(n_boot, g))
    totals = per_cluster[idx].sum(axis=1)  # (B, K)
    values = statistic(totals)
    tail = 100 * (1 - ci) / 2
    lo, hi = np.nanpercentile(values, [tail, 100 - tail])
    return float(lo), float(hi)


def _net(totals: np.ndarray) -> np.ndarray:
    return 100.0 * (totals[..., 0] - totals[..., 1]) / totals[..., 2]


def net_preference(data: pd.DataFrame, *, n_boot: int = 2000, seed: int = 0, ci: float = 0.95
                   ) -> pd.DataFrame:
    """% method, % baseline and net preference with a participant-cluster bootstrap CI.

    Parameters
    ----------
    data : validated responses (main trials are used).
    n_boot : bootstrap resamples of participants.
    seed : the bootstrap seed (each group's generator is derived from it and the group's names).
    ci : confidence level.

    Returns
    -------
    DataFrame ``experiment, question, n_answers, n_participants, pct_method, pct_no_difference,
    pct_baseline, net, net_ci_low, net_ci_high`` (percentage points; ``net = pct_method -
    pct_baseline``).
    """
    main = main_answers(data)
    rows = []
    for (experiment, question), group in main.groupby(GROUP, sort=False):
        per = group.groupby("participant")["score"].agg(
            method=lambda s: int((s > 0).sum()), baseline=lambda s: int((s < 0).sum()),
            total="size")
        arr = per[["method", "baseline", "total"]].to_numpy(dtype=float)
        tot = arr.sum(axis=0)
        lo, hi = cluster_bootstrap(arr, _net, n_boot, group_seed(seed, experiment, question), ci)
        rows.append({
            "experiment": experiment, "question": question, "n_answers": int(tot[2]),
            "n_participants": len(per),
            "pct_method": 100 * tot[0] / tot[2], "pct_no_difference": 100 * (tot[2] - tot[0] - tot[1]) / tot[2],
            "pct_baseline": 100 * tot[1] / tot[2], "net": float(_net(tot)),
            "net_ci_low": lo, "net_ci_high": hi,
        })
    return pd.DataFrame(rows)


def clip_table(data: pd.DataFrame) -> pd.DataFrame:
    """Per clip: ``experiment, question, clip, n_answers, pct_method, pct_baseline, net``."""
    main = main_answers(data)
    g = main.groupby(GROUP + ["clip"], sort=False)["score"]
    out = g.agg(n_answers="size", pct_method=lambda s: 100 * (s > 0).mean(),
                pct_baseline=lambda s: 100 * (s < 0).mean()).reset_index()
    out["net"] = out["pct_method"] - out["pct_baseline"]
    return out
