"""What the house tests read from the source: imports (every one, lazy ones included), their
lines, the room a module lives in, and the command tables (read with ``ast``, nothing imported)."""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OURS = ("b2f", "render", "study", "analysis", "contracts", "toolkit")


@dataclass(frozen=True)
class Import:
    """One imported module: its dotted name, the line, and whether it sits inside a function."""

    module: str
    line: int
    local: bool


def modules(package: str) -> list[Path]:
    """Every ``.py`` file below ``package/``."""
    return sorted((ROOT / package).rglob("*.py"))


def module_name(path: Path) -> str:
    """``b2f/model/config.py`` -> ``b2f.model.config`` (a package's ``__init__`` -> the package)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _absolute(node: ast.ImportFrom, path: Path) -> str:
    """The dotted module of a ``from ... import`` (relative ones resolved against ``path``)."""
    if not node.level:
        return node.module or ""
    base = module_name(path).split(".")
    base = base if path.name == "__init__.py" else base[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join([*base, node.module] if node.module else base)


def imports(path: Path) -> list[Import]:
    """Every import in ``path``. ``from pkg import name`` counts as ``pkg.name`` too when
    ``pkg/name`` is a module of ours (a room imported by name)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    local_nodes = {id(n) for fn in ast.walk(tree) if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
                   for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))}
    out: list[Import] = []
    for node in ast.walk(tree):
        local = id(node) in local_nodes
        if isinstance(node, ast.Import):
            out += [Import(alias.name, node.lineno, local) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, path)
            out.append(Import(base, node.lineno, local))
            for alias in node.names:
                sub = ROOT.joinpath(*f"{base}.{alias.name}".split("."))
                if base.split(".")[0] in OURS and (sub.is_dir() or sub.with_suffix(".py").is_file()):
                    out.append(Import(f"{base}.{alias.name}", node.lineno, local))
    return out


def room(module: str) -> str:
    """The room of a module of ours: ``package.room`` when ``package/room/`` is a folder, else the
    package (a flat module such as ``render.cli`` lives in the package's own room)."""
    parts = module.split(".")
    if len(parts) > 1 and (ROOT / parts[0] / parts[1]).is_dir():
        return f"{parts[0]}.{parts[1]}"
    return parts[0]


def command_table(path: Path, name: str) -> dict[str, str]:
    """``command -> entry`` of the dict literal assigned to ``name`` at module level of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in tree.body:
        target = node.target if isinstance(node, ast.AnnAssign) else (node.targets[0] if isinstance(node, ast.Assign) else None)
        if isinstance(target, ast.Name) and target.id == name and isinstance(node.value, ast.Dict):
            return {ast.literal_eval(k): ast.literal_eval(v)[0] for k, v in zip(node.value.keys, node.value.values, strict=True)}
    raise AssertionError(f"{path.relative_to(ROOT)} has no {name} table")


def module_path(module: str) -> Path | None:
    """The file of a module of ours (``pkg/mod.py`` or ``pkg/mod/__init__.py``), or None."""
    base = ROOT.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def top_level_functions(path: Path) -> set[str]:
    """Names of the functions defined at module level of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
