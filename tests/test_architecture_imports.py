"""The house's import direction, read from the source: no package imports one above it.

Every ``import`` / ``from ... import`` statement of every module is checked, including the lazy
ones inside functions (``ast.walk`` sees them all). ``docs/architecture.md`` shows the same table.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = {"b2f", "render", "study", "analysis", "contracts", "toolkit"}
#: package -> the packages of ours it may import (itself always)
MAY_IMPORT: dict[str, set[str]] = {
    "contracts": set(),
    "b2f": {"contracts"},
    "render": {"b2f", "contracts"},
    "study": {"render", "b2f", "contracts"},
    "analysis": {"contracts"},
    "toolkit": OURS,
}


def imported_top_levels(path: Path, package: str) -> set[tuple[str, int]]:
    """``(top-level module, line)`` of every import in ``path`` (relative imports are ``package``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: set[tuple[str, int]] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {(alias.name.split(".")[0], node.lineno) for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            out.add((package if node.level else (node.module or "").split(".")[0], node.lineno))
    return out


def modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_no_package_imports_one_above_it(package: str) -> None:
    allowed = MAY_IMPORT[package] | {package}
    files = modules(package)
    assert files, f"{package}/ has no modules"
    bad = [f"{path.relative_to(ROOT)}:{line} imports {name}"
           for path in files for name, line in sorted(imported_top_levels(path, package))
           if name in OURS and name not in allowed]
    assert not bad, "imports against the house's direction:\n" + "\n".join(bad)


def test_contracts_use_the_standard_library_only() -> None:
    bad = [f"{path.relative_to(ROOT)}:{line} imports {name}"
           for path in modules("contracts") for name, line in sorted(imported_top_levels(path, "contracts"))
           if name not in sys.stdlib_module_names and name not in {"contracts", "__future__"}]
    assert not bad, "contracts/ must need nothing but the standard library:\n" + "\n".join(bad)


def test_the_checker_sees_lazy_and_relative_imports(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("from . import x\n\ndef f():\n    import study.server.db\n    from analysis import load\n")
    assert {name for name, _ in imported_top_levels(src, "b2f")} == {"b2f", "study", "analysis"}
