"""``b2f study check DIR``: validate a built study package and print a summary table."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from study.manifest.check import audit_summary, check_package, format_table
from study.manifest.model import Experiment


def _describe(e: Experiment) -> str:
    """One experiment for the printed summary."""
    if e.design in ("tournament", "appropriateness"):
        return f"{e.name} ({e.design} of {', '.join(e.systems or [])}, {len(e.clips)} clips)"
    return f"{e.name} ({e.method} vs {e.baseline}, {len(e.clips)} clips)"


def check_main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="b2f study check", description=__doc__.splitlines()[0])
    parser.add_argument("package", type=Path, help="the study package folder (with manifest.json)")
    parser.add_argument("--no-hash", action="store_true", help="skip re-hashing the files")
    parser.add_argument("--no-decode", action="store_true", help="skip decoding the videos")
    parser.add_argument("--allow-incomplete-consent", action="store_true",
                        help="accept a consent without researcher, contact and approval (pilots only)")
    args = parser.parse_args(argv)
    report = check_package(args.package, verify_hashes=not args.no_hash, decode=not args.no_decode,
                           require_consent=not args.allow_incomplete_consent)
    if report.manifest is not None:
        m = report.manifest
        print(f"study {m.study.id}: {m.study.title}")
        print(f"experiments: {', '.join(_describe(e) for e in m.experiments)}")
        for e in m.experiments:
            if e.derangement:
                print(f"derangement {e.name}: " + ", ".join(f"{k}->{v}" for k, v in e.derangement.items()))
        print()
        print(format_table(report.rows))
        print()
        print(audit_summary(args.package))
        print()
    for w in report.warnings:
        print(f"warning: {w}")
    for p in report.problems:
        print(f"problem: {p}")
    print(f"{len(report.problems)} problem(s), {len(report.warnings)} warning(s): "
          f"{'OK' if report.ok else 'FAILED'}")
    return 0 if report.ok else 1
