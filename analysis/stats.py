"""Statistics that respect the design: participants are the units of analysis.

Per experiment x question:

* Wilcoxon signed-rank test of the per-participant mean score (-2..+2) against 0 with an exact
  p-value (the sign-flip distribution given the ranks; agrees with ``scipy.stats.wilcoxon``'s
  exact and permutation methods); zero method explicit, default ``"wilcox"``: participants whose
  mean is exactly 0 are dropped, as in the sign test;
* sign test of the per-participant net sign (``scipy.stats.binomtest``, ties dropped);
* the cumulative-logit model of :mod:`analysis.ordinal` (participant-clustered SEs);
* Holm correction across the questions of one experiment, done with
  ``statsmodels.stats.multitest.multipletests(p, method="holm")`` (its default is Holm-Sidak);
* effect sizes: net preference (see :mod:`analysis.distributions`) and the matched-pairs
  rank-biserial correlation, both with participant-bootstrap CIs;
* a position-bias check: P(answer favours side A) among answers that favour a side.
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
from scipy import stats
from statsmodels.stats.multitest import multipletests

from analysis.distributions import GROUP, group_seed, main_answers, net_preference
from analysis.ordinal import fit_ordinal

log = logging.getLogger(__name__)

ZERO_METHODS = ("wilcox", "pratt", "zsplit")
#: above this many non-zero values the Wilcoxon p-value uses scipy's tie-corrected normal
#: approximation instead of the exact distribution
EXACT_MAX = 200


def participant_scores(data: pd.DataFrame, *, dv: str = "score", subject: str = "participant"
                       ) -> pd.DataFrame:
    """Per experiment x question x participant: ``n, mean_score, n_method, n_baseline, net_sign``.

    ``net_sign`` is the sign of ``n_method - n_baseline`` (+1, 0, -1).
    """
    main = main_answers(data)
    g = main.groupby(GROUP + [subject], sort=False)[dv]
    out = g.agg(n="size", mean_score="mean", n_method=lambda s: int((s > 0).sum()),
                n_baseline=lambda s: int((s < 0).sum())).reset_index()
    out["net_sign"] = np.sign(out["n_method"] - out["n_baseline"]).astype(int)
    return out


def rank_biserial(x: np.ndarray, zero_method: str = "wilcox") -> float:
    """Matched-pairs rank-biserial correlation (Kerby 2014): ``(R+ - R-) / (R+ + R-)``.

    Ranks are of ``|x|``, averaged over ties; zeros are dropped (``"wilcox"``) or ranked and then
    given no sign (``"pratt"``, ``"zsplit"``: their ranks count half to each side, which cancels).
    """
    x = np.asarray(x, dtype=float)
    if zero_method == "wilcox":
        x = x[x != 0]
    if x.size == 0:
        return float("nan")
    ranks = stats.rankdata(np.abs(x))
    r_plus, r_minus = ranks[x > 0].sum(), ranks[x < 0].sum()
    denom = ranks.sum() if zero_method == "zsplit" else r_plus + r_minus
    return float((r_plus - r_minus) / denom) if denom > 0 else float("nan")


def _rank_biserial_rows(x: np.ndarray, zero_method: str) -> np.ndarray:
    """:func:`rank_biserial` of each row of ``x`` (B, n), vectorized."""
    ranks = stats.rankdata(np.abs(x), axis=1)
    zero = x == 0
    if zero_method == "wilcox":
        # zeros tie at the bottom, so a non-zero value's rank among non-zeros is rank - n_zero
        ranks = ranks - zero.sum(axis=1, keepdims=True)
    r_plus = np.where(x > 0, ranks, 0).sum(axis=1)
    r_minus = np.where(x < 0, ranks, 0).sum(axis=1)
    denom = ranks.sum(axis=1) if zero_method == "zsplit" else r_plus + r_minus
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, (r_plus - r_minus) / denom, np.nan)


def _bootstrap_rb(x: np.ndarray, zero_method: str, n_boot: int, rng: np.random.Generator,
                  ci: float) -> tuple[float, float]:
    if x.size < 2 or n_boot <= 0:
        return float("nan"), float("nan")
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    values = _rank_biserial_rows(x[idx], zero_method)
    if np.isnan(values).all():  # every resample all zeros (e.g. only "no difference" answers)
        return float("nan"), float("nan")
    tail = 100 * (1 - ci) / 2
    lo, hi = np.nanpercentile(values, [tail, 100 - tail])
    return float(lo), float(hi)


def signed_rank_test(x: np.ndarray, zero_method: str = "wilcox") -> tuple[float, float]:
    """Two-sided Wilcoxon signed-rank test of ``x`` against 0 with an exact p-value.

    The p-value comes from the exact permutation (sign-flip) distribution of R+ given the
    observed ranks, midranks for ties, computed by convolution (exact with or without ties):
    ``p = min(1, 2 * min(P(R+ <= r), P(R+ >= r)))``; above :data:`EXACT_MAX` non-zero values,
    scipy's tie-corrected normal approximation. Without ties or zeros it
    equals ``scipy.stats.wilcoxon(x, method="exact")``; with ties it equals scipy's exhaustive
    ``PermutationMethod`` result.

    Parameters
    ----------
    x : (n,) values (per-participant mean scores).
    zero_method : ``"wilcox"`` drops zeros before ranking; ``"pratt"`` ranks them and gives
        their ranks no sign; ``"zsplit"`` ranks them and splits their ranks between R+ and R-
        (a constant: same p-value as ``"pratt"``).

    Returns
    -------
    (W, p): ``W = min(R+, R-)`` (scipy's two-sided statistic) and the p-value; NaNs if every
    value is zero.
    """
    if zero_method not in ZERO_METHODS:
        raise ValueError(f"zero_method must be one of {', '.join(ZERO_METHODS)}, got {zero_method!r}")
    given = x = np.asarray(x, dtype=float)
    if zero_method == "wilcox":
        x = x[x != 0]
    ranks = stats.rankdata(np.abs(x))
    nonzero = x != 0
    if not nonzero.any():
        return float("nan"), float("nan")
    if nonzero.sum() > EXACT_MAX:  # the convolution costs O(n^3); the normal approximation
        res = stats.wilcoxon(given, zero_method=zero_method, method="asymptotic")  # is good here
        return float(res.statistic), float(res.pvalue)
    doubled = np.rint(2 * ranks[nonzero]).astype(int)  # midranks are multiples of 1/2
    positive = x[nonzero] > 0
    dist = np.zeros(int(doubled.sum()) + 1)
    dist[0] = 1.0
    for r in doubled:  # each rank is added to R+ with probability 1/2
        shifted = np.zeros_like(dist)
        shifted[r:] = dist[:-r]
        dist = 0.5 * (dist + shifted)
    obs = int(doubled[positive].sum())
    p = min(1.0, 2 * min(dist[: obs + 1].sum(), dist[obs:].sum()))
    r_plus, r_minus = ranks[x > 0].sum(), ranks[x < 0].sum()
    if zero_method == "zsplit":
        half_zero = ranks[~nonzero].sum() / 2
        r_plus, r_minus = r_plus + half_zero, r_minus + half_zero
    return float(min(r_plus, r_minus)), float(p)


def wilcoxon_test(scores: pd.DataFrame, *, dv: str = "mean_score", zero_method: str = "wilcox",
                  n_boot: int = 2000, seed: int = 0, ci: float = 0.95) -> pd.DataFrame:
    """Wilcoxon signed-rank test of per-participant scores against 0, per experiment x question.

    Parameters
    ----------
    scores : :func:`participant_scores` output (one row per participant and group).
    zero_method : passed to ``scipy.stats.wilcoxon``: ``"wilcox"`` drops zero scores,
        ``"pratt"`` ranks them and drops their ranks, ``"zsplit"`` splits their ranks.
    n_boot, seed, ci : participant bootstrap of the rank-biserial CI.

    Returns
    -------
    DataFrame ``experiment, question, n_participants, n_zero, wilcoxon_W, wilcoxon_p,
    rank_biserial, rb_ci_low, rb_ci_high`` (two-sided; ``W = min(R+, R-)``; exact p-value from
    :func:`signed_rank_test`).
    """
    if zero_method not in ZERO_METHODS:
        raise ValueError(f"zero_method must be one of {', '.join(ZERO_METHODS)}, got {zero_method!r}")
    rows = []
    for (experiment, question), group in scores.groupby(GROUP, sort=False):
        x = group[dv].to_numpy(dtype=float)
        n_zero = int((x == 0).sum())
        w, p = signed_rank_test(x, zero_method)
        lo, hi = _bootstrap_rb(x, zero_method, n_boot,
                               group_seed(seed, "rank_biserial", experiment, question), ci)
        rows.append({"experiment": experiment, "question": question, "n_participants": len(x),
                     "n_zero": n_zero, "wilcoxon_W": w, "wilcoxon_p": p,
                     "rank_biserial": rank_biserial(x, zero_method), "rb_ci_low": lo,
                     "rb_ci_high": hi})
    return pd.DataFrame(rows)


def sign_test(scores: pd.DataFrame) -> pd.DataFrame:
    """Exact sign test on per-participant net signs (ties dropped), per experiment x question.

    Returns
    -------
    DataFrame ``experiment, question, sign_n_pos, sign_n_neg, sign_n_tie, sign_p`` from
    ``scipy.stats.binomtest(n_pos, n_pos + n_neg, 0.5)`` (two-sided).
    """
    rows = []
    for (experiment, question), group in scores.groupby(GROUP, sort=False):
        s = group["net_sign"].to_numpy()
        n_pos, n_neg = int((s > 0).sum()), int((s < 0).sum())
        p = stats.binomtest(n_pos, n_pos + n_neg, 0.5).pvalue if n_pos + n_neg else np.nan
        rows.append({"experiment": experiment, "question": question, "sign_n_pos": n_pos,
                     "sign_n_neg": n_neg, "sign_n_tie": int((s == 0).sum()), "sign_p": float(p)})
    return pd.DataFrame(rows)


def ordinal_model(data: pd.DataFrame, *, subject: str = "participant") -> pd.DataFrame:
    """:func:`analysis.ordinal.fit_ordinal` per experiment x question of the main answers.

    Returns ``experiment, question, model_beta, model_se, model_ci_low, model_ci_high, model_z,
    model_p, model_odds_ratio, model_converged, model_note``.
    """
    main = main_answers(data)
    rows = []
    for (experiment, question), group in main.groupby(GROUP, sort=False):
        fit = fit_ordinal(group, subject=subject)
        rows.append({"experiment": experiment, "question": question,
                     **{f"model_{k}": fit[k] for k in
                        ("beta", "se", "ci_low", "ci_high", "z", "p", "odds_ratio", "converged",
                         "note")}})
    return pd.DataFrame(rows)


def holm(pvalues: pd.Series | np.ndarray) -> np.ndarray:
    """Holm step-down adjusted p-values (NaNs kept as NaN), via ``multipletests(method="holm")``."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = ~np.isnan(p)
    if ok.any():
        out[ok] = multipletests(p[ok], method="holm")[1]
    return out


def side_bias(data: pd.DataFrame, *, by: tuple[str, ...] = ("experiment", "question"),
              ci: float = 0.95) -> pd.DataFrame:
    """Position-bias check: P(answer favours A) among answers that favour a side.

    Returns
    -------
    DataFrame ``*by, n_sided, n_favours_a, p_favours_a, ci_low, ci_high, binom_p,
    frac_method_on_a`` (exact binomial test against 0.5 and Clopper-Pearson CI). It treats
    answers as independent; with sides randomized and balanced the method effect cancels out.
    """
    main = main_answers(data)
    rows = []
    for keys, group in main.groupby(list(by), sort=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        sided = group[group["a_score"] != 0]
        n, k = len(sided), int((sided["a_score"] > 0).sum())
        row = dict(zip(by, keys, strict=True))
        if n:
            res = stats.binomtest(k, n, 0.5)
            interval = res.proportion_ci(confidence_level=ci, method="exact")
            row.update(n_sided=n, n_favours_a=k, p_favours_a=k / n, ci_low=interval.low,
                       ci_high=interval.high, binom_p=res.pvalue)
        else:
            row.update(n_sided=0, n_favours_a=0, p_favours_a=np.nan, ci_low=np.nan,
                       ci_high=np.nan, binom_p=np.nan)
        row["frac_method_on_a"] = float((group["method_side"] == "A").mean())
        rows.append(row)
    return pd.DataFrame(rows)


def preference_stats(data: pd.DataFrame, *, zero_method: str = "wilcox", n_boot: int = 2000,
                     seed: int = 0, ci: float = 0.95, holm_family: str = "experiment",
                     model: bool = True) -> pd.DataFrame:
    """One row per experiment x question with every statistic of the report.

    Parameters
    ----------
    data : validated responses of retained participants.
    zero_method : Wilcoxon zero method (see :func:`wilcoxon_test`).
    n_boot, seed, ci : bootstrap settings for the net-preference and rank-biserial CIs.
    holm_family : ``"experiment"`` (Holm across the questions of each experiment) or ``"all"``
        (across every experiment x question).
    model : fit the ordinal model (the slowest part).

    Returns
    -------
    DataFrame: the columns of :func:`analysis.distributions.net_preference`, then
    ``n_zero, wilcoxon_W, wilcoxon_p, wilcoxon_p_holm, rank_biserial, rb_ci_low, rb_ci_high,
    sign_n_pos, sign_n_neg, sign_n_tie, sign_p, sign_p_holm``, and the ``model_*`` columns of
    :func:`ordinal_model` with ``model_p_holm``.
    """
    if holm_family not in ("experiment", "all"):
        raise ValueError(f"holm_family must be 'experiment' or 'all', got {holm_family!r}")
    net = net_preference(data, n_boot=n_boot, seed=seed, ci=ci)
    scores = participant_scores(data)
    wil = wilcoxon_test(scores, zero_method=zero_method, n_boot=n_boot, seed=seed, ci=ci)
    out = net.merge(wil.drop(columns="n_participants"), on=GROUP).merge(sign_test(scores), on=GROUP)
    if model:
        out = out.merge(ordinal_model(data), on=GROUP)
    tests = ["wilcoxon_p", "sign_p"] + (["model_p"] if model else [])
    families = out["experiment"] if holm_family == "experiment" else pd.Series(0, index=out.index)
    for column in tests:
        adjusted = pd.Series(np.nan, index=out.index)
        for _, idx in out.groupby(families, sort=False).groups.items():
            adjusted.loc[idx] = holm(out.loc[idx, column])
        out.insert(out.columns.get_loc(column) + 1, f"{column}_holm", adjusted.to_numpy())
    return out
