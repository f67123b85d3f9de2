"""``b2f analyze``: the report from a response export, and ``b2f analyze power``: study power.

    b2f analyze RESPONSES.csv --out DIR [--exclusions RULE ...] [--bootstrap N] [--seed S]
    b2f analyze sqlite:///study.db --table responses --out DIR
    b2f analyze power --participants 30 --trials 8 --effect 0.5 [--test wilcoxon] [--sims 1000]
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from analysis.exclude import DEFAULT_RULES, RULES
from analysis.power import TESTS, power_curve
from analysis.provenance import format_provenance
from analysis.report import write_report
from analysis.stats import ZERO_METHODS

log = logging.getLogger(__name__)


def _report_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="b2f analyze",
        description="Exclusions, preference distributions, statistics, figures and a report. "
                    "'b2f analyze power --help' for the power simulator.")
    p.add_argument("responses", help="responses.csv, or a database URL (sqlite:///..., "
                                     "postgresql://...)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--table", default="responses", help="database table (default: responses)")
    p.add_argument("--query", default=None, help="database SQL query instead of --table")
    p.add_argument("--exclusions", nargs="*", default=list(DEFAULT_RULES), metavar="RULE",
                   help=f"rules in order, NAME or NAME:PARAM, from {', '.join(RULES)} "
                        f"(default: {' '.join(DEFAULT_RULES)}; none: --exclusions with no rule)")
    p.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples (2000)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    p.add_argument("--ci", type=float, default=0.95, help="confidence level (0.95)")
    p.add_argument("--zero-method", choices=ZERO_METHODS, default="wilcox",
                   help="Wilcoxon zero method (wilcox: drop participants with mean 0)")
    p.add_argument("--holm-family", choices=("experiment", "all"), default="experiment",
                   help="Holm across the questions of each experiment, or across all tests")
    p.add_argument("--no-model", action="store_true", help="skip the ordinal model")
    p.add_argument("--method-label", default="method", help="the method's name in figures")
    p.add_argument("--manifest", default=None,
                   help="the study's manifest.json or package folder: needed for tournament "
                        "experiments (which system was on each side)")
    return p


def _power_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f analyze power",
                                description="Power of one question's test by simulation.")
    p.add_argument("--participants", type=int, nargs="+", required=True,
                   help="numbers of participants (one row each)")
    p.add_argument("--trials", type=int, default=8, help="main trials per participant (8)")
    p.add_argument("--effect", type=float, required=True,
                   help="latent effect, log cumulative odds towards the method")
    p.add_argument("--sd-participant", type=float, default=0.5)
    p.add_argument("--sd-clip", type=float, default=0.0)
    p.add_argument("--position-bias", type=float, default=0.0)
    p.add_argument("--test", choices=TESTS, default="wilcoxon")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--sims", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``b2f analyze``; returns the exit code."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    if args_in[:1] == ["power"]:
        a = _power_parser().parse_args(args_in[1:])
        table = power_curve(a.participants, a.trials, a.effect, sd_participant=a.sd_participant,
                            sd_clip=a.sd_clip, position_bias=a.position_bias, test=a.test,
                            alpha=a.alpha, n_sims=a.sims, seed=a.seed, progress=True)
        print(table[["n_participants", "n_trials", "effect", "test", "alpha", "power", "mc_se",
                     "mean_net"]].to_string(index=False))
        return 0

    a = _report_parser().parse_args(args_in)
    result = write_report(a.responses, a.out, table=a.table, query=a.query, rules=a.exclusions, n_boot=a.bootstrap, seed=a.seed,
                          ci=a.ci, zero_method=a.zero_method, holm_family=a.holm_family,
                          model=not a.no_model, method_label=a.method_label, manifest=a.manifest)
    flow = result.exclusions.flow
    print(f"participants: {int(flow['remaining'].iloc[0])} recruited, "
          f"{int(flow['remaining'].iloc[-1])} retained")
    cols = ["experiment", "question", "n_participants", "net", "net_ci_low", "net_ci_high",
            "wilcoxon_p_holm"]
    if not result.stats.empty:
        print(result.stats[cols].round(3).to_string(index=False))
    if not result.multi.bradley_terry.empty:
        print(result.multi.bradley_terry[["experiment", "question", "system", "score", "ci_low",
                                          "ci_high"]].round(3).to_string(index=False))
    if not result.systems.empty:
        print(format_provenance(result.systems))
    if not result.multi.appropriateness.empty:
        print(result.multi.appropriateness[["experiment", "question", "system", "matched_share",
                                            "ci_low", "ci_high", "n"]].round(3).to_string(index=False))
    print(f"report: {a.out}/report.html")
    return 0
