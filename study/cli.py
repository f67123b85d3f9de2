"""``b2f study SUBCOMMAND``: build, check, serve, export and crowd-platform commands.

:data:`SUBCOMMANDS` is the command group's table (``contracts.commands``: each entry names a room's
``cli.py`` and its command function); the ``b2f`` dispatcher (``toolkit.cli``) runs a known
subcommand itself and adds ``b2f study predict`` (``toolkit.predict``: it joins the study and the
analysis, so it lives in the conductor). :func:`main` prints the group's usage and refuses unknown
subcommands.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from contracts.commands import CommandTable, entry_point, usage_lines

#: subcommand -> ("module:function", one-line help); each function takes ``argv`` and returns the exit code
SUBCOMMANDS: CommandTable = {
    "build": ("study.stimuli.cli:build_main", "build a study package from a study TOML file"),
    "check": ("study.manifest.cli:check_main", "validate a built study package and print a summary"),
    "audit": ("study.audit.cli:audit_main", "measure what each stimulus pair can show (docs/audit.md)"),
    "serve": ("study.server.cli:serve_main", "serve a study package (Flask HIT server) for pilots"),
    "init-db": ("study.server.cli:init_db_main", "create the study database tables"),
    "export": ("study.server.cli:export_main", "export responses.csv in the analysis schema"),
    "nginx-config": ("study.server.cli:nginx_config_main", "the nginx site: media from nginx, the app instances behind it"),
    "mturk": ("study.platforms.cli:mturk_main", "MTurk HITs: create, status, approve, bonus, expire"),
    "prolific": ("study.platforms.cli:prolific_main", "print the Prolific study URL and completion codes"),
}


def main(argv: Sequence[str] | None = None) -> int:
    """``b2f study SUBCOMMAND [ARGS...]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in {"-h", "--help"}:
        print("usage: b2f study SUBCOMMAND [ARGS...]\n\nsubcommands:")
        print("\n".join(usage_lines(SUBCOMMANDS)))
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"b2f study: error: unknown subcommand {name!r}", file=sys.stderr)
        return 2
    return int(entry_point(SUBCOMMANDS[name][0])(rest) or 0)
