"""Bradley–Terry scores with Davidson ties, participant-bootstrap intervals, win rates, Holm tests.

Model (Davidson 1970): for systems *i*, *j* with log-strengths θ and tie parameter ν ≥ 0,

    P(i preferred) = e^θi / D,  P(tie) = ν·e^((θi+θj)/2) / D,  D = e^θi + e^θj + ν·e^((θi+θj)/2)

An answer favouring a side, slightly or strongly, is a win for that side's system; "no
difference" is a tie (the five-point strength is not used by the model; the win-rate matrix and
the tables keep it). Without any tie in the data, ν = 0 and the model is plain Bradley–Terry,
P(i preferred) = logistic(θi − θj) — the model ``choix.opt_pairwise`` fits (the tests compare).

Fit: maximum a-posteriori with the weak Gaussian prior ``alpha·Σθ²`` (choix's ``alpha``; it only
keeps the fit finite when a system wins or loses every comparison, and centres θ), by Newton's
method on the multinomial-logit form of the model (batched over bootstrap resamples). Scores are
θ centred to mean 0, in logits. Intervals: percentile, from resamples of whole participants
(their answers stay together), refitted each time.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd
from statsmodels.stats.multitest import multipletests

from analysis.resample import boot_p, group_rng, participant_weights

#: prior precision of the fit (choix's ``alpha``)
ALPHA: float = 1e-3
#: Newton iterations at most, and the largest step (in logits) of one iteration
MAX_ITER, MAX_STEP = 100, 2.0


def pair_index(k: int) -> list[tuple[int, int]]:
    """The unordered pairs ``(i, j)``, ``i < j``, of ``k`` systems in a fixed order."""
    return list(combinations(range(k), 2))


def _design(k: int, ties: bool) -> np.ndarray:
    """``X`` (pairs, outcomes, params): linear predictors of (i wins, j wins[, tie])."""
    pairs = pair_index(k)
    n_out, n_par = (3, k + 1) if ties else (2, k)
    x = np.zeros((len(pairs), n_out, n_par))
    for p, (i, j) in enumerate(pairs):
        x[p, 0, i] = x[p, 1, j] = 1.0
        if ties:
            x[p, 2, i] = x[p, 2, j] = 0.5
            x[p, 2, k] = 1.0  # log nu
    return x


def fit_batch(y: np.ndarray, k: int, alpha: float = ALPHA, ties: bool | None = None,
              start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fit many data sets at once.

    Parameters
    ----------
    y : (B, pairs, 3) counts per unordered pair of (i wins, j wins, ties), pairs in
        :func:`pair_index` order.
    ties : fit ν (default: when there is any tie in ``y``); without, ties are ignored.

    Returns
    -------
    (theta (B, k) centred, nu (B,)).
    """
    y = np.asarray(y, dtype=float)
    ties = bool(y[..., 2].sum() > 0) if ties is None else ties
    if not ties:
        y = y[..., :2]
    x = _design(k, ties)
    n_par = x.shape[2]
    b = y.shape[0]
    beta = np.zeros((b, n_par)) if start is None else np.array(start, dtype=float)
    if start is None and ties:
        beta[:, k] = np.log(0.5)
    n = y.sum(axis=2, keepdims=True)
    penalty = np.full(n_par, 2 * alpha)
    if ties:
        penalty[k] = 2 * alpha * 1e-3  # the tie parameter is (almost) not shrunk
    for _ in range(MAX_ITER):
        eta = np.einsum("pon,bn->bpo", x, beta)
        eta -= eta.max(axis=2, keepdims=True)
        prob = np.exp(eta)
        prob /= prob.sum(axis=2, keepdims=True)
        grad = np.einsum("pon,bpo->bn", x, y - n * prob) - penalty * beta
        # Fisher information = observed for the canonical (softmax) link
        w = n[..., None] * (np.einsum("bpo,oq->bpoq", prob, np.eye(x.shape[1]))
                            - prob[..., :, None] * prob[..., None, :])
        info = np.einsum("pon,bpoq,pqm->bnm", x, w, x) + np.diag(penalty)
        step = np.linalg.solve(info, grad[..., None])[..., 0]
        big = np.abs(step).max(axis=1, keepdims=True)
        step *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-300))
        beta += step
        if np.abs(step).max() < 1e-9:
            break
    theta = beta[:, :k] - beta[:, :k].mean(axis=1, keepdims=True)
    nu = np.exp(beta[:, k]) if ties else np.zeros(b)
    return theta, nu


def participant_counts(comparisons: pd.DataFrame, systems: list[str]) -> tuple[list[str], np.ndarray]:
    """(participants, (P, pairs, 3) counts) of one experiment × question's comparisons."""
    pos = {s: i for i, s in enumerate(systems)}
    index = {p: n for n, p in enumerate(pair_index(len(systems)))}
    parts = list(dict.fromkeys(comparisons["participant"]))
    prow = {p: n for n, p in enumerate(parts)}
    counts = np.zeros((len(parts), len(index), 3))
    for part, sys_, other, score in comparisons[["participant", "system", "other", "score"]].itertuples(index=False):
        i, j = pos[sys_], pos[other]
        if score == 0:
            outcome = 2
        else:
            outcome = 0 if (score > 0) == (i < j) else 1
        counts[prow[part], index[(min(i, j), max(i, j))], outcome] += 1
    return parts, counts


def tournament_tables(comparisons: pd.DataFrame, systems: dict[str, tuple[str, ...]] | None = None,
                      *, n_boot: int = 2000, seed: int = 0, ci: float = 0.95,
                      alpha: float = ALPHA) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Scores, win rates and pairwise tests of every tournament experiment × question.

    Parameters
    ----------
    comparisons : :data:`analysis.designs.COMPARISON_COLUMNS` rows.
    systems : experiment -> its systems (in the study file's order); default: those seen.

    Returns
    -------
    ``bradley_terry`` (``question, system, score, ci_low, ci_high`` then ``experiment, rank,
    nu, n_participants, n_comparisons``), ``win_rates`` (``experiment, question, system,
    opponent, wins, ties, losses, n, win_rate`` with ties counted half) and ``pairwise``
    (``experiment, question, system, other, diff, ci_low, ci_high, p, p_holm``; Holm over the
    pairs of each experiment × question).
    """
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    lo_q, hi_q = 100 * (1 - ci) / 2, 100 * (1 + ci) / 2
    bt_rows, win_rows, pair_rows = [], [], []
    for (exp, question), rows in comparisons.groupby(["experiment", "question"], sort=False):
        names = list((systems or {}).get(exp) or dict.fromkeys([*rows["system"], *rows["other"]]))
        k = len(names)
        parts, counts = participant_counts(rows, names)
        total = counts.sum(axis=0)
        ties = bool(total[:, 2].sum() > 0)
        theta, nu = fit_batch(total[None], k, alpha, ties)
        weights = participant_weights(len(parts), n_boot, group_rng(seed, "bt", str(exp), str(question)))
        boot_y = np.einsum("bp,pqo->bqo", weights, counts)
        start = np.repeat(np.append(theta[0], np.log(nu[0]) if ties else [])[None], n_boot, axis=0)
        boot_theta, _ = fit_batch(boot_y, k, alpha, ties, start=start)
        lo, hi = np.percentile(boot_theta, [lo_q, hi_q], axis=0)
        order = np.argsort(-theta[0], kind="stable")
        rank = np.empty(k, dtype=int)
        rank[order] = np.arange(1, k + 1)
        for i, name in enumerate(names):
            bt_rows.append({"question": question, "system": name, "score": theta[0, i],
                            "ci_low": lo[i], "ci_high": hi[i], "experiment": exp,
                            "rank": int(rank[i]), "nu": nu[0], "n_participants": len(parts),
                            "n_comparisons": int(total[[p for p, ij in enumerate(pair_index(k)) if i in ij]].sum())})
        win_rows += _win_rows(exp, question, names, total)
        pair_rows += _pair_rows(exp, question, names, theta[0], boot_theta, (lo_q, hi_q))
    bt = pd.DataFrame(bt_rows, columns=["question", "system", "score", "ci_low", "ci_high",
                                        "experiment", "rank", "nu", "n_participants",
                                        "n_comparisons"])
    wins = pd.DataFrame(win_rows, columns=["experiment", "question", "system", "opponent", "wins",
                                           "ties", "losses", "n", "win_rate"])
    pairwise = pd.DataFrame(pair_rows, columns=["experiment", "question", "system", "other",
                                                "diff", "ci_low", "ci_high", "p", "p_holm"])
    return bt, wins, pairwise


def _win_rows(exp: str, question: str, names: list[str], total: np.ndarray) -> list[dict]:
    """Both directions of every pair's wins, ties and losses (ties counted half in ``win_rate``)."""
    rows = []
    for p, (i, j) in enumerate(pair_index(len(names))):
        wi, wj, t = total[p]
        n = wi + wj + t
        for a, b, wa, wb in ((i, j, wi, wj), (j, i, wj, wi)):
            rows.append({"experiment": exp, "question": question, "system": names[a],
                         "opponent": names[b], "wins": int(wa), "ties": int(t),
                         "losses": int(wb), "n": int(n),
                         "win_rate": (wa + t / 2) / n if n else np.nan})
    return rows


def _pair_rows(exp: str, question: str, names: list[str], theta: np.ndarray, boot_theta: np.ndarray,
               quantiles: tuple[float, float]) -> list[dict]:
    """Every pair's score difference (the better system first), its bootstrap interval and p (Holm)."""
    pairs = pair_index(len(names))
    diffs = np.stack([boot_theta[:, i] - boot_theta[:, j] for i, j in pairs], axis=1)
    pvals = boot_p(diffs)
    p_holm = multipletests(pvals, method="holm")[1] if len(pvals) else pvals
    dlo, dhi = np.percentile(diffs, list(quantiles), axis=0)
    rows = []
    for p, (i, j) in enumerate(pairs):
        a, b = (i, j) if theta[i] >= theta[j] else (j, i)
        sign = 1 if a == i else -1
        rows.append({"experiment": exp, "question": question, "system": names[a],
                     "other": names[b], "diff": theta[a] - theta[b],
                     "ci_low": dlo[p] if sign > 0 else -dhi[p],
                     "ci_high": dhi[p] if sign > 0 else -dlo[p],
                     "p": pvals[p], "p_holm": p_holm[p]})
    return rows
