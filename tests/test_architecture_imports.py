"""The house's import direction, read from the source: no package imports one above it, and
inside a package no room imports one it must not.

Every ``import`` / ``from ... import`` statement of every module is checked, including the lazy
ones inside functions (``ast.walk`` sees them all). ``docs/architecture.md`` shows the same tables.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest
from architecture_support import imports, room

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


#: b2f's rooms -> the b2f rooms each may import (itself and the package's ``__init__`` always).
#: Bottom to top: motion; mocap, model; official, training, inference, synth, export, arkit; evaluation.
B2F_ROOMS: dict[str, set[str]] = {
    "b2f.motion": set(),
    "b2f.mocap": {"b2f.motion"},
    "b2f.model": {"b2f.motion"},
    "b2f.official": {"b2f.model", "b2f.motion"},
    "b2f.training": {"b2f.model", "b2f.motion", "b2f.mocap"},
    "b2f.inference": {"b2f.model", "b2f.motion", "b2f.mocap"},
    "b2f.arkit": {"b2f.model", "b2f.official", "b2f.training", "b2f.motion"},
    "b2f.synth": {"b2f.arkit", "b2f.mocap", "b2f.motion"},
    "b2f.export": {"b2f.arkit", "b2f.mocap", "b2f.motion"},
    "b2f.evaluation": {"b2f.inference", "b2f.training", "b2f.synth", "b2f.model", "b2f.motion", "b2f.mocap"},
}
#: room -> rooms (or packages) of ours it never imports
NEVER: dict[str, set[str]] = {
    # the stimulus builder writes packages; serving, simulating and crowd platforms come after it
    "study.stimuli": {"study.server", "study.simulate", "study.platforms", "study.audit"},
    # the manifest is read by everyone and reads nobody: no builder, no server, no model
    "study.manifest": {"study.stimuli", "study.server", "study.audit", "study.simulate", "study.platforms",
                       "render", "b2f"},
    "study.audit": {"study.server", "study.simulate", "study.platforms"},
    "study.server": {"study.stimuli", "study.audit", "study.simulate", "study.platforms", "render", "b2f"},
    "study.platforms": {"study.stimuli", "study.audit", "study.simulate", "render", "b2f"},
    # the observers draw the package's plan (study.manifest.plan), not the server's
    "study.simulate": {"study.stimuli", "study.server", "study.platforms", "render", "b2f"},
    "render.avatar": {"render.character"},
}


def _room_of_ours(module: str) -> str | None:
    return room(module) if module.split(".")[0] in OURS else None


def room_violations(package: str) -> list[str]:
    """``file:line imports module`` for every import against :data:`B2F_ROOMS` / :data:`NEVER`."""
    bad = []
    for path in modules(package):
        here = room(".".join(path.relative_to(ROOT).with_suffix("").parts))
        for imp in imports(path):
            there = _room_of_ours(imp.module)
            if there is None or there == here:
                continue
            allowed = B2F_ROOMS.get(here)
            if allowed is not None and there.startswith("b2f.") and there not in allowed:
                bad.append(f"{path.relative_to(ROOT)}:{imp.line} imports {imp.module} ({here} may import {sorted(allowed) or 'no other b2f room'})")
            if there in NEVER.get(here, set()) or there.split(".")[0] in NEVER.get(here, set()):
                bad.append(f"{path.relative_to(ROOT)}:{imp.line} imports {imp.module} ({here} never imports {there})")
    return bad


def test_every_b2f_room_is_in_the_table() -> None:
    rooms = {room(".".join(p.relative_to(ROOT).with_suffix("").parts)) for p in modules("b2f")}
    assert rooms - {"b2f"} == set(B2F_ROOMS), "add the new room to B2F_ROOMS (and docs/architecture.md)"
    assert not [p for p in (ROOT / "b2f").glob("*.py") if p.name != "__init__.py"], "b2f/ keeps no flat modules"


@pytest.mark.parametrize("package", ["b2f", "render", "study"])
def test_no_room_imports_one_it_must_not(package: str) -> None:
    bad = room_violations(package)
    assert not bad, "imports against the rooms' direction:\n" + "\n".join(bad)


def test_the_room_checker_sees_a_wrong_import(tmp_path: Path) -> None:
    assert room("b2f.motion.fk") == "b2f.motion" and room("render.cli") == "render"
    assert room("study.manifest.model") == "study.manifest"
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from b2f.evaluation.metrics import l2_error\n")
    found = imports(src)
    assert [(i.module, i.local) for i in found] == [("b2f.evaluation.metrics", True)]


#: the packages whose imports sit at the top of the module (``toolkit/cli.py`` too)
TOP_IMPORTS = ("b2f", "render", "analysis", "contracts", "toolkit/cli.py")
#: what a function may import on use: heavy optional dependencies, and the modules that import
#: pyrender (only after the entry point chose the GL platform, ``render.gl.configure``)
LAZY_ALLOWED = ("torch", "onnx", "onnxruntime", "pyrender", "OpenGL", "matplotlib", "render.scene",
                "b2f.inference.streaming_onnx")


def lazy_import_problems(path: Path) -> list[str]:
    """Function-local imports of ``path`` that are not allowed, or allowed but give no reason (a
    comment on the line or the line above)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    bad = []
    for imp in imports(path):
        if not imp.local:
            continue
        where = f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name}:{imp.line}"
        if not any(imp.module == m or imp.module.startswith(m + ".") for m in LAZY_ALLOWED):
            bad.append(f"{where} imports {imp.module} inside a function: move it to the top")
        elif "#" not in lines[imp.line - 1] and not lines[imp.line - 2].strip().startswith("#"):
            bad.append(f"{where} imports {imp.module} on use without a comment giving the reason")
    return bad


@pytest.mark.parametrize("package", TOP_IMPORTS)
def test_imports_sit_at_the_top(package: str) -> None:
    files = [ROOT / package] if package.endswith(".py") else modules(package)
    bad = [problem for path in files for problem in lazy_import_problems(path)]
    assert not bad, "\n".join(bad)


def test_the_lazy_import_check(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("def f():\n    import json\n\ndef g():\n    import torch\n\ndef h():\n"
                   "    import onnx  # optional extra\n")
    problems = lazy_import_problems(src)
    assert len(problems) == 2 and "json" in problems[0] and "torch" in problems[1]


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_every_room_is_a_package(package: str) -> None:
    # pyproject's setuptools find packages only folders with an __init__.py: a room without one
    # would be missing from an installed wheel
    rooms = {path.parent for path in modules(package)}
    missing = [str(r.relative_to(ROOT)) for r in sorted(rooms) if not (r / "__init__.py").is_file()]
    assert not missing, f"rooms without __init__.py: {missing}"
