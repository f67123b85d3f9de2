"""The command tables' one format: ``name -> (entry, one-line help)``.

An entry is ``"package.room.cli"`` (that module's ``main``) or ``"package.room.cli:function"`` when
one room's ``cli.py`` holds several commands. The function takes the arguments after the command
name and returns the exit code. Tables: ``toolkit.cli.COMMANDS`` and each command group's
``SUBCOMMANDS`` (``study.cli``, ``render.character.cli``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence

CommandTable = dict[str, tuple[str, str]]
EntryPoint = Callable[[Sequence[str] | None], int]


def split_entry(entry: str) -> tuple[str, str]:
    """``"pkg.mod:func"`` -> ``("pkg.mod", "func")``; ``"pkg.mod"`` -> ``("pkg.mod", "main")``."""
    module, _, function = entry.partition(":")
    return module, function or "main"


def entry_point(entry: str) -> EntryPoint:
    """Import the entry's module and return its command function."""
    module, function = split_entry(entry)
    return getattr(importlib.import_module(module), function)


def usage_lines(table: CommandTable) -> list[str]:
    """``"  name  help"`` lines of a command table, names padded to one width."""
    width = max(len(name) for name in table)
    return [f"  {name:<{width}}  {help_}" for name, (_, help_) in table.items()]
