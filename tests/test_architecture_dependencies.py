"""Every third-party module our packages import is declared in ``pyproject.toml``.

A module-level import must be in ``[project.dependencies]`` (or in the extra that guards the file,
:data:`GUARDED`); a function-local one (a heavy optional dependency imported on use) in the
dependencies or in an extra. Import names map to distribution names with
``importlib.metadata.packages_distributions()`` (an import name with no installed distribution
is taken as its own distribution name).
"""

from __future__ import annotations

import functools
import importlib.metadata
import re
import sys

import pytest
import tomllib
from architecture_support import OURS, ROOT, imports, modules

#: extra -> the files (or folders, ending in ``/``) whose module-level imports it declares
#: (importing them needs the extra): the render room's GL modules need pyrender, which
#: scripts/install.sh installs without its pinned PyOpenGL (pyproject.toml); the Dask engine is
#: imported by the builder only for a cluster build (``[build] scheduler``)
GUARDED: dict[str, set[str]] = {"render": {"render/"}, "cluster": {"study/stimuli/dask_engine.py"}}


def _guarded_by(file: str, entries: set[str]) -> bool:
    return any(file == e or (e.endswith("/") and file.startswith(e)) for e in entries)


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def declared() -> tuple[set[str], dict[str, set[str]]]:
    """``(dependencies, extra -> its distributions)`` of pyproject.toml, canonical names."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    name = lambda req: _canonical(re.match(r"[A-Za-z0-9._-]+", req).group(0))  # noqa: E731
    extras = {extra: {name(r) for r in reqs} for extra, reqs in project.get("optional-dependencies", {}).items()}
    return {name(r) for r in project["dependencies"]}, extras


@functools.cache
def _providers() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


def distributions(import_name: str) -> set[str]:
    """The canonical distribution names that provide the top-level module ``import_name``."""
    found = _providers().get(import_name) or [import_name]
    return {_canonical(d) for d in found}


def third_party_imports() -> list[tuple[str, int, str, bool]]:
    """``(file, line, top-level module, local)`` of every import of a module not ours or stdlib."""
    out = []
    for package in OURS:
        for path in modules(package):
            for imp in imports(path):
                top = imp.module.split(".")[0]
                if top and top not in OURS and top not in sys.stdlib_module_names and top != "__future__":
                    out.append((str(path.relative_to(ROOT)), imp.line, top, imp.local))
    return out


def undeclared() -> list[str]:
    deps, extras = declared()
    in_any_extra = set().union(*extras.values()) if extras else set()
    bad = []
    for file, line, top, local in third_party_imports():
        dists = distributions(top)
        guard = set().union(*(extras[e] for e, files in GUARDED.items() if _guarded_by(file, files)))
        ok = deps | guard | (in_any_extra if local else set())
        if not dists & ok:
            where = "an extra or [project.dependencies]" if local else "[project.dependencies]"
            bad.append(f"{file}:{line} imports {top} ({'/'.join(sorted(dists))}), not declared in {where}")
    return bad


def test_the_reader_sees_the_declarations() -> None:
    deps, extras = declared()
    assert {"torch", "numpy", "flask", "pygltflib"} <= deps
    assert {"onnx", "onnxruntime"} <= extras["streaming"]
    assert "pillow" in distributions("PIL") and "pyopengl" in distributions("OpenGL")


def test_every_third_party_import_is_declared() -> None:
    bad = undeclared()
    assert not bad, "declare these in pyproject.toml:\n" + "\n".join(bad)


@pytest.mark.parametrize("name", ["requests", "boto3"])
def test_optional_imports_are_found(name: str) -> None:
    assert any(top == name for _, _, top, _ in third_party_imports())
