"""Small modules: no file over :data:`MAX_FILE_LINES` lines and no function over
:data:`MAX_FUNCTION_LINES` (decorators included), read from the source."""

from __future__ import annotations

import ast

import pytest
from architecture_support import ROOT, modules

MAX_FILE_LINES = 450
MAX_FUNCTION_LINES = 60
#: the packages the rule covers
PACKAGES = ("b2f", "render", "analysis", "contracts", "study", "toolkit")


def function_lengths(source: str) -> list[tuple[str, int, int]]:
    """``(name, first line, lines)`` of every function and method, nested ones included."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
            out.append((node.name, first, node.end_lineno - first + 1))
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_no_file_is_too_long(package: str) -> None:
    long = [f"{p.relative_to(ROOT)}: {n} lines" for p in modules(package)
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_FILE_LINES]
    assert not long, f"files over {MAX_FILE_LINES} lines:\n" + "\n".join(long)


@pytest.mark.parametrize("package", PACKAGES)
def test_no_function_is_too_long(package: str) -> None:
    long = [f"{p.relative_to(ROOT)}:{line} {name}: {n} lines" for p in modules(package)
            for name, line, n in function_lengths(p.read_text(encoding="utf-8")) if n > MAX_FUNCTION_LINES]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(long)


def test_the_measure_counts_decorators_and_nested_functions() -> None:
    src = "@dec\ndef f():\n    def g():\n        return 1\n    return g\n"
    assert sorted(function_lengths(src)) == [("f", 1, 5), ("g", 3, 2)]
