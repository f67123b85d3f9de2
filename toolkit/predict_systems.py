"""``b2f study predict`` for tournament and appropriateness experiments (issue 29).

The model observer (``study.simulate.observer.observer``, docs/audit.md) answers a
tournament pair like any pair: its evidence for the method side's system is the audit's
between-side difference in face motion and body–face coupling. Its answers go through the
analysis of real responses (``analysis.designs``, ``analysis.bradley_terry``,
``analysis.appropriateness``, after the default exclusions), which gives

* the **expected ranking**: Bradley–Terry scores with participant-bootstrap intervals of
  ``participants`` observers per experiment;
* the **participants needed to separate adjacent systems**: ``sims`` simulated studies of
  N observers per experiment; a pair counts as separated when its Holm-adjusted bootstrap p (over
  the pairs of the experiment × question, as the report computes it) is below 0.05; the smallest
  N of :data:`toolkit.predict_observers.SIZES` (bisection) where at least 80 % of the studies
  separate it. The studies are simulated once, at the largest N, and subsampled
  (``toolkit.predict_power.SubsampledPower``: the same answers as simulating every N afresh),
  with enough resamples per study for the first Holm step (``search_resamples``);
* per appropriateness system, the expected matched share and the N at which 80 % of the sets
  find it different from 50 % (Holm over the systems).

A model, not people: the numbers say what the stimuli can show, not what people will see.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis.designs import read_designs
from study.audit.audit import write_audit
from study.simulate.observer import ObserverSettings
from toolkit.predict_observers import SIZES, observer_responses
from toolkit.predict_power import (
    SubsampledPower,
    analyse_observers,
    search_resamples,
    smallest_size,
)

log = logging.getLogger(__name__)

#: columns of ``ranking.csv``
RANKING_COLUMNS: tuple[str, ...] = ("experiment", "question", "rank", "system", "score", "ci_low",
                                    "ci_high", "participants")
#: columns of ``separation.csv``: adjacent systems of the expected ranking
SEPARATION_COLUMNS: tuple[str, ...] = ("experiment", "question", "system", "other", "diff",
                                       "n_for_80_power", "participants")
#: columns of ``appropriateness_prediction.csv``
APPROPRIATENESS_COLUMNS: tuple[str, ...] = ("experiment", "question", "system", "matched_share",
                                            "ci_low", "ci_high", "n_for_80_power", "participants")


@dataclass
class SystemsPrediction:
    """The three tables (empty when the package has no such experiment)."""

    ranking: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(RANKING_COLUMNS)))
    separation: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(SEPARATION_COLUMNS)))
    appropriateness: pd.DataFrame = field(
        default_factory=lambda: pd.DataFrame(columns=list(APPROPRIATENESS_COLUMNS)))


def design_experiments(package: str | Path) -> list[str]:
    """The package's tournament and appropriateness experiments."""
    return [e for e, d in read_designs(package).experiments.items() if d != "pairwise"]


def pairwise_experiments(package: str | Path) -> list[str]:
    """The package's pairwise (method vs baseline) experiments."""
    return [e for e, d in read_designs(package).experiments.items() if d == "pairwise"]


def _separation_rows(ranking: pd.DataFrame, needed: Callable[[tuple], int | None],
                     participants: int) -> list[dict]:
    """One row per neighbouring pair of the ranking: the score difference and the N to separate them."""
    rows = []
    for (exp, question), group in ranking.groupby(["experiment", "question"], sort=False):
        ordered = list(group.sort_values("rank").itertuples(index=False))
        for a, b in zip(ordered, ordered[1:], strict=False):
            rows.append({"experiment": exp, "question": question, "system": a.system, "other": b.system,
                         "diff": a.score - b.score,
                         "n_for_80_power": needed((exp, question, frozenset((a.system, b.system)))),
                         "participants": participants})
    return rows


def predict_systems(package: str | Path, *, participants: int = 40, seed: int = 0, settings=None,
                    sims: int = 20, n_boot: int = 1000, n_boot_search: int | None = None,
                    sizes: Sequence[int] | None = None) -> SystemsPrediction:
    """Expected ranking, separation N and appropriateness of the package's multi-system
    experiments (module doc); ``settings`` are the observer's (``ObserverSettings``);
    ``n_boot_search``: resamples per simulated study of the search (default
    ``toolkit.predict_power.search_resamples``)."""
    exps = design_experiments(package)
    if not exps:
        return SystemsPrediction()
    if not (Path(package) / "audit" / "audit.csv").is_file():  # the observer answers from the audit
        write_audit(package)
    cfg = settings or ObserverSettings()
    sizes = tuple(sizes or SIZES)
    data = observer_responses(package, participants, seed=seed, settings=cfg, experiments=exps)
    ms = analyse_observers(data, package, n_boot=n_boot, seed=seed)

    needed_resamples = search_resamples(package, exps)
    if n_boot_search is not None and n_boot_search < needed_resamples:
        log.warning("n_boot_search = %d: below the %d resamples the first Holm step needs, some "
                    "separations can never be found (toolkit.predict_power.search_resamples)",
                    n_boot_search, needed_resamples)
    power = SubsampledPower(package, sizes[-1], settings=cfg, experiments=exps, sims=sims, seed=seed,
                            n_boot=n_boot_search or needed_resamples)

    def needed(key: tuple) -> int | None:
        return smallest_size(power, key, sizes)

    bt = ms.bradley_terry
    ranking = (bt.assign(_q=pd.factorize(bt["question"])[0])
               .sort_values(["experiment", "_q", "rank"], kind="stable").assign(participants=participants))
    sep_rows = _separation_rows(ranking, needed, participants)
    appr_rows = [{"experiment": r.experiment, "question": r.question, "system": r.system,
                  "matched_share": r.matched_share, "ci_low": r.ci_low, "ci_high": r.ci_high,
                  "n_for_80_power": needed((r.experiment, r.question, r.system)), "participants": participants}
                 for r in ms.appropriateness.itertuples(index=False)]
    out = SystemsPrediction(
        ranking=ranking[list(RANKING_COLUMNS)].reset_index(drop=True),
        separation=pd.DataFrame(sep_rows, columns=list(SEPARATION_COLUMNS)),
        appropriateness=pd.DataFrame(appr_rows, columns=list(APPROPRIATENESS_COLUMNS)))
    for table in (out.separation, out.appropriateness):
        table["n_for_80_power"] = table["n_for_80_power"].astype("Int64")
    return out


def format_systems(pred: SystemsPrediction, largest: int) -> str:
    """The printed tables."""
    lines = []
    for (exp, question), rows in pred.ranking.groupby(["experiment", "question"], sort=False):
        lines.append(f"{exp} / {question}: expected ranking (Bradley-Terry score, 95 % CI)")
        for r in rows.itertuples(index=False):
            lines.append(f"  {r.rank}. {r.system:<16} {r.score:+.2f} ({r.ci_low:+.2f}, {r.ci_high:+.2f})")
        sep = pred.separation[(pred.separation["experiment"] == exp) & (pred.separation["question"] == question)]
        for r in sep.itertuples(index=False):
            n = f"> {largest}" if pd.isna(r.n_for_80_power) else str(r.n_for_80_power)
            lines.append(f"     {r.system} vs {r.other}: N for 80 % power {n}")
    for r in pred.appropriateness.itertuples(index=False):
        n = f"> {largest}" if pd.isna(r.n_for_80_power) else str(r.n_for_80_power)
        lines.append(f"{r.experiment} / {r.question}: {r.system} matched {100 * r.matched_share:.0f} % "
                     f"({100 * r.ci_low:.0f}, {100 * r.ci_high:.0f}); N for 80 % power {n}")
    return "\n".join(lines)
