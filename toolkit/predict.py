"""``b2f study predict PKG``: the study's predicted result, from the stimuli.

The model observer (``study.simulate.observer.observer``, ``docs/audit.md``) takes the study
``--participants`` times per experiment, offline, each with the server's own trial plan
(``study.simulate.offline``, no HTTP); its answers go through the same analysis as real responses
(``analysis.report.analyze``: validation, re-mapping, exclusions, bootstrap CIs, ordinal model)
and ``analysis.power`` gives the participants needed for 80 % power per experiment x question.
It lives in the conductor because it joins the study and the analysis (docs/architecture.md).

Writes ``DIR/prediction.csv`` with ``experiment, question, net, ci_low, ci_high,
n_for_80_power`` (then ``beta``, ``sd_clip``, ``participants``; ``beta`` is the ordinal
model's effect, or the observer's mean evidence when the model cannot be fitted): ``net`` in points (-100..+100)
for the method side with its 95 % CI; ``n_for_80_power`` empty when even the largest size
tried (:data:`SIZES`) does not reach 80 %.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.power import simulate_power
from analysis.report import analyze
from contracts.files import atomic_write_text
from study.audit.audit import write_audit
from study.server.served_study import load_package
from study.simulate.observer import ObserverSettings, observer_evidence, read_audit
from toolkit.predict_observers import SIZES, TARGET_POWER, observer_responses
from toolkit.predict_systems import (
    design_experiments,
    format_systems,
    pairwise_experiments,
    predict_systems,
)

log = logging.getLogger(__name__)

#: the columns of prediction.csv (the first six are pinned)
COLUMNS: tuple[str, ...] = ("experiment", "question", "net", "ci_low", "ci_high", "n_for_80_power",
                            "beta", "sd_clip", "participants")
def _evidence(package: Path, experiment: str, question: str, settings: ObserverSettings) -> tuple[float, float]:
    """Mean and SD over the experiment's pairs of the observer's evidence, in noise units (the
    fallback effect and the ``sd_clip`` of the power simulation)."""
    ev = [observer_evidence(r, question, settings) / settings.noise
          for r in read_audit(package).values() if r["experiment"] == experiment and r["kind"] == "main"]
    return (float(np.mean(ev)) if ev else 0.0), (float(np.std(ev)) if len(ev) > 1 else 0.0)


def participants_for_power(effect: float, n_trials: int, *, sd_clip: float, alpha: float,
                           n_sims: int, seed: int) -> int | None:
    """The smallest of :data:`SIZES` whose Wilcoxon power (``analysis.power.simulate_power``)
    reaches :data:`TARGET_POWER`, or None (a bisection over the sizes; power grows with N)."""
    if not math.isfinite(effect) or effect == 0:
        return None

    def power(n: int) -> float:
        return simulate_power(n, n_trials, effect, sd_participant=0.0, sd_clip=sd_clip, alpha=alpha,
                              n_sims=n_sims, seed=seed)["power"]

    lo, hi = 0, len(SIZES) - 1
    if power(SIZES[hi]) < TARGET_POWER:
        return None
    while lo < hi:
        mid = (lo + hi) // 2
        if power(SIZES[mid]) >= TARGET_POWER:
            hi = mid
        else:
            lo = mid + 1
    return SIZES[lo]


def predict(package: str | Path, *, participants: int = 40, seed: int = 0, noise: float | None = None,
            n_sims: int = 200, n_boot: int = 1000) -> pd.DataFrame:
    """The predicted preference table (:data:`COLUMNS`) of the model observer on ``package``.

    Runs the audit first when ``PKG/audit/audit.csv`` is missing.
    """
    package = Path(package)
    if participants < 2:
        raise ValueError(f"--participants must be >= 2, got {participants}")
    if not (package / "audit" / "audit.csv").is_file():
        write_audit(package)
    cfg = ObserverSettings() if noise is None else replace(ObserverSettings(), noise=noise)
    if cfg.noise <= 0:
        raise ValueError(f"--noise must be > 0, got {cfg.noise}")
    if not pairwise_experiments(package):  # the table is of pairwise experiments only
        return pd.DataFrame(columns=list(COLUMNS)).astype({"n_for_80_power": "Int64"})
    data = observer_responses(package, participants, seed=seed, settings=cfg)
    result = analyze(data, seed=seed, n_boot=n_boot, manifest=package)  # designs: docs/manifest.md
    pkg = load_package(package)
    n_trials = pkg.presentation.main_trials
    alpha = 0.05 / max(1, len(pkg.question_ids))
    rows = []
    for r in result.stats.to_dict("records"):
        beta = float(r.get("model_beta", float("nan")))
        mean_evidence, spread = _evidence(package, r["experiment"], r["question"], cfg)
        if not math.isfinite(beta):  # the ordinal model could not be fitted (few observers, separation)
            beta = mean_evidence
        n80 = participants_for_power(beta, n_trials, sd_clip=spread, alpha=alpha, n_sims=n_sims, seed=seed)
        rows.append({"experiment": r["experiment"], "question": r["question"], "net": r["net"],
                     "ci_low": r["net_ci_low"], "ci_high": r["net_ci_high"], "n_for_80_power": n80,
                     "beta": beta, "sd_clip": spread, "participants": participants})
    out = pd.DataFrame(rows, columns=list(COLUMNS))
    out["n_for_80_power"] = out["n_for_80_power"].astype("Int64")
    return out


def format_prediction(table: pd.DataFrame) -> str:
    """The printed table."""
    lines = [f"{'experiment':<12} {'question':<15} {'net (95 % CI)':<24} N for 80 % power"]
    for r in table.itertuples(index=False):
        n = "> " + str(SIZES[-1]) if pd.isna(r.n_for_80_power) else str(r.n_for_80_power)
        lines.append(f"{r.experiment:<12} {r.question:<15} {f'{r.net:+.1f} ({r.ci_low:+.1f}, {r.ci_high:+.1f})':<24} {n}")
    return "\n".join(lines)


def _write_systems(args: argparse.Namespace) -> None:
    """The multi-system predictions (tournaments / appropriateness, issue 29) when the study has any."""
    if not design_experiments(args.package):
        return
    cfg = ObserverSettings() if args.noise is None else replace(ObserverSettings(), noise=args.noise)
    if args.sims < 1:
        raise ValueError(f"--sims must be >= 1, got {args.sims}")
    multi = predict_systems(args.package, participants=args.participants, seed=args.seed, settings=cfg,
                            sims=args.sims)
    print(format_systems(multi, SIZES[-1]))
    for name, frame in (("ranking", multi.ranking), ("separation", multi.separation),
                        ("appropriateness_prediction", multi.appropriateness)):
        if not frame.empty:
            atomic_write_text(args.out / f"{name}.csv",
                              frame.to_csv(index=False, lineterminator="\n", float_format="%.4g"))
            print(f"written: {args.out / f'{name}.csv'}")


def main(argv: Sequence[str] | None = None) -> int:
    """``b2f study predict``."""
    p = argparse.ArgumentParser(prog="b2f study predict", description=__doc__.splitlines()[0])
    p.add_argument("package", type=Path, help="a built study package")
    p.add_argument("--participants", type=int, default=40, help="model observers per experiment (default 40)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise", type=float, default=None, help="observer noise (default 1.0; docs/audit.md)")
    p.add_argument("--out", type=Path, required=True, help="folder for prediction.csv")
    p.add_argument("--sims", type=int, default=20,
                   help="simulated studies per N when sizing tournaments / appropriateness (default 20)")
    args = p.parse_args(argv)
    table = predict(args.package, participants=args.participants, seed=args.seed, noise=args.noise)
    path = args.out / "prediction.csv"
    atomic_write_text(path, table.to_csv(index=False, lineterminator="\n", float_format="%.4g"))
    print("Predicted by the model observer (not people), from the stimulus audit:")
    print(format_prediction(table))
    print(f"written: {path}")
    _write_systems(args)
    return 0
