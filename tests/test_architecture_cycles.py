"""No import cycle between our modules, read from the source (issue 39).

The graph has an arrow from a module to every module of ours it imports, lazy imports inside
functions included (a lazy import hides a cycle from Python, not from the reader). ``from pkg
import name`` points at ``pkg.name`` when that is a module, else at ``pkg`` itself. The implicit
import of a parent package is not an arrow (``import a.b`` runs ``a/__init__`` first, which is not
a dependency of ``a.b``'s design). ``bench/`` and ``scripts/`` sit on top and may import any
package, but never the tests.
"""

from __future__ import annotations

import ast
from pathlib import Path

from architecture_support import OURS, ROOT, module_name, module_path

TOOLS = ("bench", "scripts")


def _targets(node: ast.Import | ast.ImportFrom, path: Path) -> list[str]:
    """The modules of ours one import statement points at."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:
        base = module_name(path).split(".")
        base = base if path.name == "__init__.py" else base[:-1]
        base = base[: len(base) - node.level + 1]
        mod = ".".join([*base, node.module] if node.module else base)
    else:
        mod = node.module or ""
    subs = [f"{mod}.{a.name}" for a in node.names if module_path(f"{mod}.{a.name}") is not None]
    plain = len(subs) < len(node.names)  # some names are not modules: they come from ``mod`` itself
    return [*subs, mod] if plain else subs


def import_graph(roots: tuple[str, ...] = OURS) -> dict[str, set[str]]:
    """``module -> modules of ours it imports`` for every module below ``roots``."""
    graph: dict[str, set[str]] = {}
    for package in roots:
        for path in sorted((ROOT / package).rglob("*.py")):
            here = module_name(path)
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            out = graph.setdefault(here, set())
            for node in ast.walk(tree):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    out |= {t for t in _targets(node, path)
                            if t.split(".")[0] in OURS and module_path(t) is not None and t != here}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_no_import_cycle_between_our_modules() -> None:
    found = cycles(import_graph())
    assert not found, "import cycles (each line: the modules that import each other):\n" + "\n".join(
        " <-> ".join(c) for c in found)


def test_the_cycle_finder_sees_a_lazy_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    assert "study.manifest.model" in import_graph(("study",))["study.manifest.reader"]


def test_tools_never_import_the_tests() -> None:
    tests = {p.stem for p in (ROOT / "tests").glob("*.py")}
    bad = []
    for package in TOOLS:
        for path in sorted((ROOT / package).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            for node in ast.walk(ast.parse(text, filename=str(path))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
                bad += [f"{path.relative_to(ROOT)}:{node.lineno} imports {n}" for n in names
                        if n.split(".")[0] in tests | {"tests"}]
            if '"tests"' in text and "sys.path" in text:
                bad.append(f"{path.relative_to(ROOT)}: puts tests/ on sys.path")
    assert not bad, "bench/ and scripts/ import the tests' helpers:\n" + "\n".join(bad)
