"""The command tables' string dispatch obeys the house's rules, read from the source.

``toolkit/cli.py`` (:data:`COMMANDS`, :data:`GROUP_COMMANDS`) and each command group's
``SUBCOMMANDS`` (``study/cli.py``, ``render/character/cli.py``) name modules as strings
(``contracts.commands``): every entry must name a module that exists and defines the function, in
a package the table's own package may import; the dispatcher itself imports nothing heavy at
module level, so ``b2f analyze`` never loads torch.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from architecture_support import ROOT, imports, module_path, top_level_functions
from test_architecture_imports import MAY_IMPORT, NEVER, room_violations

from contracts.commands import split_entry

#: table file -> the tables in it
TABLES = {
    "toolkit/cli.py": ("COMMANDS",),
    "study/cli.py": ("SUBCOMMANDS",),
    "render/character/cli.py": ("SUBCOMMANDS",),
}


def table_entries() -> list[tuple[str, str, str]]:
    """``(table file, command, entry)`` of every command table, read with ``ast``."""
    out = []
    for file, names in TABLES.items():
        tree = ast.parse((ROOT / file).read_text(encoding="utf-8"))
        for node in tree.body:
            target = node.target if isinstance(node, ast.AnnAssign) else None
            if isinstance(target, ast.Name) and target.id in (*names, "GROUP_COMMANDS"):
                value = ast.literal_eval(node.value)
                tables = value.values() if target.id == "GROUP_COMMANDS" else [value]
                out += [(file, cmd, entry) for table in tables for cmd, (entry, _) in table.items()]
    return out


ENTRIES = table_entries()


def test_every_table_was_read() -> None:
    assert {file for file, _, _ in ENTRIES} == set(TABLES)
    assert any(cmd == "predict" for file, cmd, _ in ENTRIES if file == "toolkit/cli.py")


@pytest.mark.parametrize(("file", "command", "entry"), ENTRIES, ids=[f"{f}:{c}" for f, c, _ in ENTRIES])
def test_entry_exists_with_its_function(file: str, command: str, entry: str) -> None:
    module, function = split_entry(entry)
    path = module_path(module)
    assert path is not None, f"{file}: {command!r} names {module}, which does not exist"
    assert function in top_level_functions(path), f"{file}: {command!r}: {module} has no {function}()"


def dispatch_problem(file: str, command: str, entry: str) -> str | None:
    """Why the table in ``file`` may not dispatch ``command`` to ``entry``, or None."""
    package = file.split("/")[0]
    target = split_entry(entry)[0]
    if target.split(".")[0] not in MAY_IMPORT[package] | {package}:
        return f"{file}: {command!r} dispatches to {target}, above {package}"
    table_room = ".".join(Path(file).parts[:2]) if len(Path(file).parts) > 2 else package
    if ".".join(target.split(".")[:2]) in NEVER.get(table_room, set()):
        return f"{file}: {command!r} dispatches to {target}, a room {table_room} never imports"
    return None


@pytest.mark.parametrize(("file", "command", "entry"), ENTRIES, ids=[f"{f}:{c}" for f, c, _ in ENTRIES])
def test_entry_obeys_the_import_rules(file: str, command: str, entry: str) -> None:
    assert dispatch_problem(file, command, entry) is None


def test_the_dispatch_check_sees_an_upward_entry() -> None:
    assert "above study" in dispatch_problem("study/cli.py", "predict", "toolkit.predict")
    assert dispatch_problem("toolkit/cli.py", "predict", "toolkit.predict") is None


def test_the_tables_rooms_obey_the_room_rules() -> None:
    assert not room_violations("toolkit") and not [v for v in room_violations("render") if "character/cli" in v]


def test_the_dispatcher_imports_nothing_heavy() -> None:
    # toolkit/cli.py at module level: the standard library, contracts and the b2f package's __init__
    top = [i for i in imports(ROOT / "toolkit" / "cli.py") if not i.local]
    bad = [i.module for i in top if i.module.split(".")[0] not in sys.stdlib_module_names
           and i.module not in {"b2f", "contracts", "contracts.commands", "__future__"}]
    assert not bad, f"toolkit/cli.py imports {bad} at module level: dispatch by string instead"


def test_analyze_never_loads_torch() -> None:
    code = ("import sys\nfrom toolkit.cli import main\n"
            "try:\n    main(['analyze', '--help'])\nexcept SystemExit:\n    pass\n"
            "bad = [m for m in ('torch', 'pyrender', 'OpenGL') if m in sys.modules]\n"
            "assert not bad, bad\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
