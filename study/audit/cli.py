"""``b2f study audit PKG``: measure what a study package's stimuli can show (``docs/audit.md``)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from study.audit.audit import read_audit_summary, write_audit


def audit_main(argv: Sequence[str] | None = None) -> int:
    """``b2f study audit PKG``."""
    p = argparse.ArgumentParser(prog="b2f study audit", description=__doc__.splitlines()[0])
    p.add_argument("package", type=Path, help="a built study package")
    p.add_argument("--no-screen", action="store_true",
                   help="skip decoding the videos (no on-screen inset motion energy)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random-pairing null draws")
    args = p.parse_args(argv)
    paths = write_audit(args.package, screen=not args.no_screen, seed=args.seed)
    print(read_audit_summary(args.package))
    for name, path in paths.items():
        print(f"  {name:<8} {path}")
    return 0
