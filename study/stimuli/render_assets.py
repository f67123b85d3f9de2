"""The files a study's render settings name, carried to workers that do not share the client's
filesystem.

An :class:`AssetBundle` holds the bytes of each file ``[render]`` names (``smplx_model``,
``character``, ``character_mapping``) with the files they need beside them (a character's default
``<name>.mapping.toml``, a ``.gltf``'s buffers and textures), under one content hash. A Dask
client scatters it once; each worker writes it once per machine into
``$TMPDIR/b2f-assets/<hash>/`` (:func:`materialise`) and renders from there.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from contracts.files import atomic_write_bytes
from render.character.mapping import default_mapping_path

#: ``[render]`` keys that name a file
FILE_KEYS: tuple[str, ...] = ("smplx_model", "character", "character_mapping")


@dataclass
class AssetBundle:
    """``files``: relative POSIX name -> bytes; ``names``: ``[render]`` key -> its file's name;
    ``sha256``: the content hash of both (set by :func:`collect_assets`)."""

    files: dict[str, bytes] = field(default_factory=dict)
    names: dict[str, str] = field(default_factory=dict)
    sha256: str = ""

    def digest(self) -> str:
        """Content hash of every name and its bytes."""
        h = hashlib.sha256()
        for name in sorted(self.files):
            h.update(name.encode() + b"\0" + hashlib.sha256(self.files[name]).digest())
        for key in sorted(self.names):
            h.update(f"{key}={self.names[key]}\0".encode())
        return h.hexdigest()

    @property
    def nbytes(self) -> int:
        return sum(len(b) for b in self.files.values())


def _gltf_references(path: Path) -> list[str]:
    """The relative files a ``.gltf`` names (buffers and images that are not embedded)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read the glTF JSON ({exc})") from None
    uris = [item.get("uri") for kind in ("buffers", "images") for item in doc.get(kind, [])]
    return [u for u in uris if u and not u.startswith("data:")]


def _add(bundle: AssetBundle, folder: str, path: Path, rel: str) -> str:
    name = str(PurePosixPath(folder) / rel)
    if PurePosixPath(rel).is_absolute() or ".." in PurePosixPath(rel).parts:
        raise ValueError(f"{path}: a referenced file {rel!r} lies outside the character's folder")
    try:
        bundle.files[name] = path.read_bytes()
    except OSError as exc:
        raise FileNotFoundError(f"{path}: cannot read ({exc})") from None
    return name


def collect_assets(render_config: dict[str, Any]) -> AssetBundle | None:
    """The bundle of the files ``render_config`` names, or ``None`` when it names none."""
    bundle = AssetBundle()
    for key in FILE_KEYS:
        value = render_config.get(key)
        if value is None:
            continue
        path = Path(value)
        bundle.names[key] = _add(bundle, key, path, path.name)
        if key == "character":
            if path.suffix.lower() == ".gltf":
                for rel in _gltf_references(path):
                    _add(bundle, key, path.parent / rel, rel)
            beside = default_mapping_path(path)
            if render_config.get("character_mapping") is None and beside.is_file():
                _add(bundle, key, beside, beside.name)
    if not bundle.names:
        return None
    bundle.sha256 = bundle.digest()
    return bundle


def materialise(bundle: AssetBundle, root: Path) -> dict[str, Path]:
    """Write ``bundle`` under ``root/<sha256>/`` once (atomically, so concurrent workers on one
    machine are safe) and return the ``[render]`` keys with their local paths."""
    base = root / bundle.sha256
    for name, data in bundle.files.items():
        target = base / name
        if not (target.is_file() and target.stat().st_size == len(data)):
            atomic_write_bytes(target, data)
    return {key: base / name for key, name in bundle.names.items()}
