"""``b2f study SUBCOMMAND``: build, check, serve, export and crowd-platform commands."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from b2f.cli import run_subcommand

#: subcommand -> (module, one-line help); each module has ``main(argv=None) -> int``
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "build": ("study.build_cli", "build a study package from a study TOML file"),
    "check": ("study.check", "validate a built study package and print a summary"),
    "serve": ("study.server.cli", "serve a study package (Flask HIT server) for pilots"),
    "init-db": ("study.server.initdb", "create the study database tables"),
    "export": ("study.export", "export responses.csv in the analysis schema"),
    "mturk": ("study.mturk", "MTurk HITs: create, status, approve, bonus, expire"),
    "prolific": ("study.prolific", "print the Prolific study URL and completion codes"),
}


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in {"-h", "--help"}:
        width = max(len(n) for n in SUBCOMMANDS)
        print("usage: b2f study SUBCOMMAND [ARGS...]\n\nsubcommands:")
        for name, (_, help_) in SUBCOMMANDS.items():
            print(f"  {name:<{width}}  {help_}")
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"b2f study: error: unknown subcommand {name!r}", file=sys.stderr)
        return 2
    return run_subcommand(SUBCOMMANDS[name][0], rest, f"b2f study {name}")
