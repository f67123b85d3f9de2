"""Power of the study's tests by simulation (the generative model of :mod:`analysis.simulate`)."""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats
from tqdm import tqdm

from analysis.ordinal import MIN_CLUSTERS, fit_ordinal
from analysis.remap import A_SCORE
from analysis.simulate import THRESHOLDS, _cut
from analysis.stats import signed_rank_test

log = logging.getLogger(__name__)

TESTS = ("wilcoxon", "sign", "ordinal")


def _simulate_scores(rng: np.random.Generator, n_participants: int, n_trials: int, effect: float,
                     sd_participant: float, sd_clip: float, position_bias: float,
                     thresholds: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """One question's answers: method-side scores (P, T) in -2..2 and sides x (P, T) in {-1, 1}."""
    u = rng.normal(0, sd_participant, (n_participants, 1))
    v = rng.normal(0, sd_clip, (1, n_trials))
    x = np.tile(np.repeat([1.0, -1.0], [(n_trials + 1) // 2, n_trials // 2]), (n_participants, 1))
    x = rng.permuted(x, axis=1)
    latent = x * (effect + u + v) + position_bias + rng.logistic(size=x.shape)
    a_score = 2 - _cut(latent, thresholds)  # +2 strongly A .. -2 strongly B
    return a_score * x, x


def _p_value(test: str, scores: np.ndarray, x: np.ndarray, zero_method: str) -> float:
    if test == "wilcoxon":
        p = signed_rank_test(scores.mean(axis=1), zero_method)[1]
        return 1.0 if np.isnan(p) else p
    if test == "sign":
        signs = np.sign((scores > 0).sum(axis=1) - (scores < 0).sum(axis=1))
        n_pos, n = int((signs > 0).sum()), int((signs != 0).sum())
        return float(stats.binomtest(n_pos, n, 0.5).pvalue) if n else 1.0

    responses = {v: k for k, v in A_SCORE.items()}
    frame = pd.DataFrame({
        "response": [responses[int(s)] for s in (scores * x).ravel()],
        "method_side": np.where(x.ravel() > 0, "A", "B"),
        "participant": np.repeat(np.arange(scores.shape[0]), scores.shape[1]),
    })
    p = fit_ordinal(frame)["p"]
    return 1.0 if np.isnan(p) else float(p)


def simulate_power(n_participants: int, n_trials: int, effect: float, *,
                   sd_participant: float = 0.5, sd_clip: float = 0.0, position_bias: float = 0.0,
                   thresholds: Sequence[float] = THRESHOLDS, test: str = "wilcoxon",
                   zero_method: str = "wilcox", alpha: float = 0.05, n_sims: int = 1000,
                   seed: int = 0, progress: bool = False) -> dict:
    """Power of one test for one question by Monte Carlo simulation.

    Parameters
    ----------
    n_participants, n_trials : design (main trials per participant, one answer per trial).
    effect : latent effect towards the method (log cumulative odds; 0 = no preference).
    sd_participant, sd_clip : SDs of participant and clip random effects on the latent scale.
    position_bias : latent shift towards side A.
    thresholds : the four latent cut points.
    test : ``"wilcoxon"`` (per-participant means), ``"sign"`` or ``"ordinal"`` (clustered model).
    alpha : two-sided level (use the Holm-adjusted level of the smallest p for a conservative
        family-wise figure, e.g. ``0.05 / 3``).
    n_sims, seed : Monte Carlo settings.

    Returns
    -------
    dict with the settings and ``power``, ``mc_se`` (Monte Carlo standard error), ``mean_net``
    (mean net preference in percentage points across simulations).
    """
    if test not in TESTS:
        raise ValueError(f"test must be one of {', '.join(TESTS)}, got {test!r}")
    if n_participants < 2 or n_trials < 1 or n_sims < 1:
        raise ValueError("need n_participants >= 2, n_trials >= 1 and n_sims >= 1")

    if test == "ordinal" and n_participants < MIN_CLUSTERS:
        raise ValueError(f"the ordinal model needs at least {MIN_CLUSTERS} participants")
    rng = np.random.default_rng(seed)
    hits, nets = 0, []
    for _ in tqdm(range(n_sims), desc=f"power ({test})", disable=not progress):
        scores, x = _simulate_scores(rng, n_participants, n_trials, effect, sd_participant,
                                     sd_clip, position_bias, thresholds)
        nets.append(100 * ((scores > 0).mean() - (scores < 0).mean()))
        hits += _p_value(test, scores, x, zero_method) < alpha
    power = hits / n_sims
    return {"test": test, "n_participants": n_participants, "n_trials": n_trials,
            "effect": effect, "sd_participant": sd_participant, "sd_clip": sd_clip,
            "position_bias": position_bias, "alpha": alpha, "n_sims": n_sims, "seed": seed,
            "power": power, "mc_se": float(np.sqrt(power * (1 - power) / n_sims)),
            "mean_net": float(np.mean(nets))}


def power_curve(participants: Sequence[int], n_trials: int, effect: float, **kwargs
                ) -> pd.DataFrame:
    """:func:`simulate_power` for each number of participants; one row each."""
    return pd.DataFrame([simulate_power(n, n_trials, effect, **kwargs) for n in participants])
