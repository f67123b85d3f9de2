"""The audit's settings, read from the package alone: the ``[audit]`` thresholds and the
``[render]`` layout of the study file the manifest carries verbatim (``study_file``)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from render.config import RenderConfig
from study.manifest.fields import Table
from study.stimuli.config import AuditConfig
from study.stimuli.parse_study import parse_audit

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def _study_tables(study_file: str, where: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(study_file)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where}: study_file is not valid TOML ({exc})") from None


def audit_config(study_file: str, where: Path) -> AuditConfig:
    """The ``[audit]`` table of the study file (defaults where absent)."""
    data = _study_tables(study_file, where)
    return parse_audit(Table(data["audit"], "audit", where) if "audit" in data else None)


def render_config(study_file: str, where: Path) -> RenderConfig:
    """The ``render.config.RenderConfig`` the package was rendered with (layout keys only matter)."""
    raw = dict(_study_tables(study_file, where).get("render", {}))
    raw.pop("smplx_model", None)  # a path next to the study file; irrelevant for the layout
    try:
        return RenderConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: [render]: {exc}") from None
