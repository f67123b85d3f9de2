"""The power search of ``b2f study predict`` for tournaments and appropriateness (issue 39).

A pair of systems (an appropriateness system) counts as *separated* by one simulated study of
N observers per experiment when its Holm-adjusted participant-bootstrap p is below
:data:`ALPHA`; its power at N is the share of ``sims`` simulated studies that separate it.

Two ways to get that share:

* :func:`simulated_power` (the reference, and the search before issue 39): at every N, ``sims``
  fresh sets of N observers are simulated and analysed end to end as the report analyses
  responses (``analysis.multisystem``: ``tournament_tables``, ``appropriateness_table``);
* :class:`SubsampledPower` (what ``b2f study predict`` uses): the ``sims`` sets are simulated
  once, at the largest N, and reduced to each retained observer's counts; the study of N
  observers is the first N observers of each set. Observer ``i``'s draws (bias, lapse, trial
  plan, answers) depend on the seed and ``i`` alone (``study.simulate.offline``) and the default
  exclusions judge each participant alone, so the first N of the large set *are* the set the
  reference simulates at N; the bootstrap at N draws from the same generators
  (``analysis.resample.group_rng``) over the same participants in the same order, so it gives
  exactly the reference's shares (``tests/test_predict_power.py``), without re-simulating or
  re-running the pandas pipeline per N.

The per-study p is the report's: percentile-interval inversion of participant resamples, Holm
over the pairs (systems) of an experiment x question. The report draws 2,000 resamples; the
search affords fewer per study, and with ``B`` resamples the p cannot go below ``2 / (B + 1)``:
at the 200 the search used before issue 39, Holm over the six pairs of a four-system tournament
left no p below ``6 * 2 / 201 = 0.06``, so no pair could ever be separated (it answered "> 256"
for every such pair). :func:`search_resamples` takes enough for the first Holm step; the
shares then agree with the report's 2,000 within the simulation's error
(``bench/predict_power.py``). A normal approximation from the resamples' SE (no floor) was tried
and rejected: at small N it was far more conservative than the report's test (share 0.40
against 1.00 at N = 8 on the 4-system test package, with 200 resamples).

:func:`smallest_size` is the bisection over the sizes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.bradley_terry import ALPHA as BT_PRIOR
from analysis.bradley_terry import fit_batch, pair_index, participant_counts
from analysis.designs import Designs, infer_designs, read_designs, split_designs
from analysis.exclude import apply_exclusions
from analysis.load import load_responses
from analysis.multisystem import MultiSystem, analyze_multisystem
from analysis.remap import remap_responses
from analysis.resample import boot_p, group_rng, participant_weights
from study.simulate.observer import ObserverSettings
from study.simulate.offline import observer_id
from toolkit.predict_observers import TARGET_POWER, observer_responses

#: significance level of a separation (Holm-adjusted)
ALPHA = 0.05
#: the fewest resamples per simulated study
MIN_RESAMPLES = 200
#: tail resamples a pair may have and still pass the first Holm step (see :func:`search_resamples`)
TAIL_RESAMPLES = 1
#: the report's label of the method side (``analysis.report``)
METHOD_LABEL = "B2F"
#: a separation key: ``(experiment, question, frozenset({system, other}))`` of a tournament pair,
#: ``(experiment, question, system)`` of an appropriateness system
Key = tuple
Power = Callable[[int], dict[Key, float]]


def set_seed(seed: int, rep: int) -> int:
    """The observers' seed of simulated study ``rep`` (0-based) of the search."""
    return seed + 7919 * (rep + 1)


def retained_main(data: pd.DataFrame, package: str | Path) -> tuple[pd.DataFrame, Designs]:
    """(retained main answers, designs) of observer responses, as the report gets them
    (validation, re-mapping, the default exclusions)."""
    kept = apply_exclusions(remap_responses(load_responses(data))).retained
    main = kept[kept["kind"] == "main"]
    return main, infer_designs(main, read_designs(package))


def analyse_observers(data: pd.DataFrame, package: str | Path, *, n_boot: int, seed: int) -> MultiSystem:
    """``analysis.multisystem.MultiSystem`` of observer responses (default exclusions)."""
    main, designs = retained_main(data, package)
    return analyze_multisystem(main, designs, n_boot=n_boot, seed=seed, ci=0.95, method_label=METHOD_LABEL)[1]


def separated(ms: MultiSystem) -> dict[Key, bool]:
    """Which tournament pairs (unordered) and appropriateness systems are significant."""
    out: dict[Key, bool] = {}
    for r in ms.pairwise.itertuples(index=False):
        out[(r.experiment, r.question, frozenset((r.system, r.other)))] = bool(r.p_holm < ALPHA)
    for r in ms.appropriateness.itertuples(index=False):
        out[(r.experiment, r.question, r.system)] = bool(r.p_holm < ALPHA)
    return out


def simulated_power(package: str | Path, n: int, *, settings: ObserverSettings, experiments: Sequence[str],
                    sims: int, seed: int, n_boot: int) -> dict[Key, float]:
    """The reference: share of ``sims`` fresh simulated studies of ``n`` observers per experiment
    that separate each key, every study simulated and analysed end to end with ``n_boot``
    resamples (the report's percentile test)."""
    hits: dict[Key, int] = {}
    for rep in range(sims):
        runs = observer_responses(package, n, seed=set_seed(seed, rep), settings=settings, experiments=experiments)
        for key, sep in separated(analyse_observers(runs, package, n_boot=n_boot, seed=seed + rep)).items():
            hits[key] = hits.get(key, 0) + int(sep)
    return {k: v / sims for k, v in hits.items()}


def holm(p: np.ndarray) -> np.ndarray:
    """Holm-adjusted p-values of ``p`` (m,) (statsmodels' ``multipletests(method="holm")``
    without its ``gc.collect()`` per call, which dominated the search)."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate(p[order] * (len(p) - np.arange(len(p)))))
    out = np.empty_like(adj)
    out[order] = adj
    return out


@dataclass(frozen=True)
class _Tournament:
    """One experiment x question of one simulated set: its systems, and per retained observer
    (in the analysis' order) the observer number and the (pairs, 3) win / loss / tie counts."""

    experiment: str
    question: str
    names: tuple[str, ...]
    observer: np.ndarray  # (P,) int
    counts: np.ndarray  # (P, pairs, 3)


@dataclass(frozen=True)
class _Votes:
    """One appropriateness system of one experiment x question of one set: per retained observer
    (in the analysis' order) the observer number and the matched / mismatched vote counts."""

    experiment: str
    question: str
    system: str
    observer: np.ndarray  # (P,) int
    matched: np.ndarray  # (P,)
    mismatched: np.ndarray  # (P,)


def _observer_numbers(participants: pd.Series, experiment: str, largest: int) -> np.ndarray:
    ids = {observer_id(experiment, i): i for i in range(largest)}
    return np.array([ids[p] for p in participants], dtype=int)


def _reduce(main: pd.DataFrame, designs: Designs, largest: int) -> tuple[list[_Tournament], list[_Votes]]:
    """The per-observer counts the tournament and appropriateness analyses start from."""
    _, comparisons, votes = split_designs(main, designs, METHOD_LABEL)
    tours = []
    for (exp, question), rows in comparisons.groupby(["experiment", "question"], sort=False):
        names = list(designs.systems.get(exp) or dict.fromkeys([*rows["system"], *rows["other"]]))
        parts, counts = participant_counts(rows, names)
        tours.append(_Tournament(exp, question, tuple(names),
                                 _observer_numbers(pd.Series(parts), exp, largest), counts))
    appr = []
    for (exp, question, system), g in votes.groupby(["experiment", "question", "system"], sort=False):
        per = g.assign(m=g["score"] > 0, mm=g["score"] < 0).groupby("participant", sort=False)[["m", "mm"]].sum()
        appr.append(_Votes(exp, question, system, _observer_numbers(per.index.to_series(), exp, largest),
                           per["m"].to_numpy(float), per["mm"].to_numpy(float)))
    return tours, appr


def _tournament_p(t: _Tournament, n: int, n_boot: int, seed: int) -> dict[Key, float]:
    """``tournament_tables``' p of every pair (before Holm), on the observers numbered < ``n``."""
    counts = t.counts[t.observer < n]
    if not len(counts):
        return {}
    k = len(t.names)
    total = counts.sum(axis=0)
    ties = bool(total[:, 2].sum() > 0)
    theta, nu = fit_batch(total[None], k, BT_PRIOR, ties)
    weights = participant_weights(len(counts), n_boot, group_rng(seed, "bt", str(t.experiment), str(t.question)))
    boot_y = np.einsum("bp,pqo->bqo", weights, counts)
    start = np.repeat(np.append(theta[0], np.log(nu[0]) if ties else [])[None], n_boot, axis=0)
    boot_theta, _ = fit_batch(boot_y, k, BT_PRIOR, ties, start=start)
    pairs = pair_index(k)
    diffs = np.stack([boot_theta[:, i] - boot_theta[:, j] for i, j in pairs], axis=1)
    p = boot_p(diffs)
    return {(t.experiment, t.question, frozenset((t.names[i], t.names[j]))): float(x)
            for (i, j), x in zip(pairs, p, strict=True)}


def _votes_p(v: _Votes, n: int, n_boot: int, seed: int) -> float | None:
    """``appropriateness_table``'s p of a 50 % matched share on the observers numbered < ``n``
    (None: no such observer; NaN: no matched or mismatched vote)."""
    keep = v.observer < n
    if not keep.any():
        return None
    m, mm = v.matched[keep], v.mismatched[keep]
    w = participant_weights(len(m), n_boot, group_rng(seed, "appr", str(v.experiment), str(v.question), str(v.system)))
    bm, bn = w @ m, w @ (m + mm)
    boot = np.divide(bm, bn, out=np.full(n_boot, np.nan), where=bn > 0)
    boot = boot[~np.isnan(boot)]
    return float(boot_p((boot - 0.5)[:, None])[0]) if len(boot) else float("nan")


class SubsampledPower:
    """Separation shares at any N up to ``largest`` from ``sims`` sets simulated once at ``largest``
    (module doc); calling it with N gives the same shares as :func:`simulated_power` at N with
    the same ``n_boot``."""

    def __init__(self, package: str | Path, largest: int, *, settings: ObserverSettings,
                 experiments: Sequence[str], sims: int, seed: int, n_boot: int) -> None:
        self.largest, self.sims, self.seed, self.n_boot = largest, sims, seed, n_boot
        self._sets = []
        for rep in range(sims):
            runs = observer_responses(package, largest, seed=set_seed(seed, rep), settings=settings,
                                      experiments=experiments)
            self._sets.append(_reduce(*retained_main(runs, package), largest))
        self._cache: dict[int, dict[Key, float]] = {}

    def _separated(self, rep: int, n: int) -> dict[Key, bool]:
        tours, appr = self._sets[rep]
        seed = self.seed + rep  # the analysis seed of study ``rep`` (simulated_power)
        out: dict[Key, bool] = {}
        for t in tours:  # Holm over the pairs of the experiment x question
            p = _tournament_p(t, n, self.n_boot, seed)
            out.update(zip(p, holm(np.array(list(p.values()))) < ALPHA, strict=True))
        groups: dict[tuple[str, str], list[tuple[str, float]]] = {}
        for v in appr:
            p = _votes_p(v, n, self.n_boot, seed)
            if p is not None:
                groups.setdefault((v.experiment, v.question), []).append((v.system, p))
        for (exp, question), rows in groups.items():  # Holm over the systems with a p
            p = np.array([x for _, x in rows])
            adj = np.full(len(p), np.nan)
            ok = ~np.isnan(p)
            if ok.any():
                adj[ok] = holm(p[ok])
            for (system, _), a in zip(rows, adj, strict=True):
                out[(exp, question, system)] = bool(a < ALPHA)
        return out

    def __call__(self, n: int) -> dict[Key, float]:
        if not 1 <= n <= self.largest:
            raise ValueError(f"N = {n} is outside 1..{self.largest}, the size the observers were simulated at")
        if n not in self._cache:
            hits: dict[Key, int] = {}
            for rep in range(self.sims):
                for key, sep in self._separated(rep, n).items():
                    hits[key] = hits.get(key, 0) + int(sep)
            self._cache[n] = {k: v / self.sims for k, v in hits.items()}
        return self._cache[n]


def search_resamples(package: str | Path, experiments: Sequence[str]) -> int:
    """Bootstrap resamples per simulated study: at least :data:`MIN_RESAMPLES`, and enough that a
    pair with :data:`TAIL_RESAMPLES` resamples on the wrong side of 0 still passes the first Holm
    step, ``2 (1 + TAIL_RESAMPLES) / (B + 1) < ALPHA / m`` for the most tests ``m`` of an
    experiment x question (pairs of a tournament, systems of an appropriateness test): 480 for a
    four-system tournament (six pairs). With fewer, the percentile p's floor ``2 / (B + 1)`` hides
    every separation (module doc)."""
    designs = read_designs(package)
    tests = [len(designs.systems.get(e, ())) * (len(designs.systems.get(e, ())) - 1) // 2
             if designs.design(e) == "tournament" else len(designs.systems.get(e, ())) for e in experiments]
    m = max([1, *tests])
    return max(MIN_RESAMPLES, math.floor(2 * (1 + TAIL_RESAMPLES) * m / ALPHA))


def smallest_size(power: Power, key: Key, sizes: Sequence[int]) -> int | None:
    """The smallest of ``sizes`` whose power for ``key`` reaches :data:`TARGET_POWER` (bisection;
    power grows with N), or None when even the largest does not."""
    if power(sizes[-1]).get(key, 0.0) < TARGET_POWER:
        return None
    lo, hi = 0, len(sizes) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if power(sizes[mid]).get(key, 0.0) >= TARGET_POWER:
            hi = mid
        else:
            lo = mid + 1
    return sizes[lo]
