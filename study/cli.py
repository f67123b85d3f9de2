"""``b2f study SUBCOMMAND``: build, check, serve, export and crowd-platform commands.

:data:`SUBCOMMANDS` is the command group's table; the ``b2f`` dispatcher (``toolkit.cli``) runs a
known subcommand's ``main`` itself. :func:`main` prints the group's usage and refuses unknown
subcommands.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

#: subcommand -> (module, one-line help); each module has ``main(argv=None) -> int``
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "build": ("study.build.cli", "build a study package from a study TOML file"),
    "check": ("study.package.check", "validate a built study package and print a summary"),
    "audit": ("study.audit.cli", "measure what each stimulus pair can show (docs/audit.md)"),
    # the prediction joins the study (observer, plan) and the analysis, so it lives in the
    # conductor (toolkit/), which may import both (docs/architecture.md)
    "predict": ("toolkit.predict", "predict the study's result with the model observer, and N for 80 % power"),
    "serve": ("study.server.cli", "serve a study package (Flask HIT server) for pilots"),
    "init-db": ("study.server.initdb", "create the study database tables"),
    "export": ("study.server.export", "export responses.csv in the analysis schema"),
    "mturk": ("study.platforms.mturk", "MTurk HITs: create, status, approve, bonus, expire"),
    "prolific": ("study.platforms.prolific", "print the Prolific study URL and completion codes"),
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
    return int(importlib.import_module(SUBCOMMANDS[name][0]).main(rest) or 0)
