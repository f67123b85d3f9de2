"""Stage 2c: the study's ``[render]`` table checked against ``render.config.RenderConfig`` (paths
resolved, a character loaded once so a bad one fails before anything renders), and the character's
manifest record and content key."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

from render.character.rig import load_rig, rig_key
from render.config import RenderConfig
from study.stimuli.clips import shown_path
from study.stimuli.config import StudyConfig

#: ``[render]`` keys that name a file (relative to the study file's folder)
PATH_KEYS: tuple[str, ...] = ("smplx_model", "character", "character_mapping")


def render_settings(config: StudyConfig) -> dict[str, Any]:
    """The ``[render]`` table as ``RenderConfig`` keyword arguments (errors name the key)."""
    known = {f.name: f for f in fields(RenderConfig)}
    out: dict[str, Any] = {}
    for key, value in config.render.items():
        if key not in known:
            raise ValueError(f"{config.source_path}: [render] {key}: unknown key (known keys: "
                             f"{', '.join(sorted(known))})")
        if isinstance(value, list):
            value = tuple(value)
        if key in PATH_KEYS and value is not None:
            p = Path(value)
            value = p if p.is_absolute() else config.base_dir / p
            if not value.is_file():
                raise FileNotFoundError(f"{config.source_path}: [render] {key}: {value} not found")
        out[key] = value
    try:
        RenderConfig(**out)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{config.source_path}: [render]: {exc}") from None
    if out.get("character") is not None:
        try:  # a bad character fails the build before anything is rendered
            load_rig(out["character"], out.get("character_mapping"))
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"{config.source_path}: [render] character: {exc}") from None
    return out


def character_record(render_config: dict[str, Any], base_dir: Path) -> dict[str, Any] | None:
    """The manifest's ``character`` (file, content hash with the mapping's, maps), or ``None``."""
    if render_config.get("character") is None:
        return None
    rig = load_rig(render_config["character"], render_config.get("character_mapping"))
    return {"file": shown_path(rig.character.path, base_dir), "sha256": rig.key,
            "skeleton": rig.skeleton.convention, "joints_mapped": len(rig.skeleton.named(rig.character)),
            "arkit_found": len(rig.face.found), "arkit_missing": len(rig.face.missing)}


def character_key(render_config: dict[str, Any]) -> str | None:
    """Content hash of the character file (and its mapping): edited characters re-render."""
    if render_config.get("character") is None:
        return None
    return rig_key(render_config["character"], render_config.get("character_mapping"))
