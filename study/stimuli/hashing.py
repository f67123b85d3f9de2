"""Content hashes and the build cache of the stimulus builder.

Every product of a build (a generated face, ARKit weights, a video) has an *input key*: the
SHA-256 of a canonical JSON description of everything it was made from (clip content hashes,
checkpoint hashes, the style embedding's bytes, the render settings, the condition, the toolkit
version). ``DIR/.cache/<kind>/<key>.json`` records what a key produced; a product is up to date when
its record exists and the file it names is present with the recorded size and hash.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contracts.files import sha256_file
from study.manifest.writer import write_json_atomic

#: bump when the meaning of a cached product changes (invalidates every cache entry)
BUILD_VERSION = 2  # 2: stored ARKit weights are clamped to [0, 1] (b2f.arkit.converter.clamp_arkit)


def sha256_array(array: np.ndarray) -> str:
    """Hex SHA-256 of an array's dtype, shape and C-order bytes."""
    a = np.ascontiguousarray(array)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def input_key(**parts: Any) -> str:
    """Hex SHA-256 of ``parts`` as canonical JSON (sorted keys; paths and tuples as strings/lists)."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot hash {type(value).__name__}")


@dataclass
class BuildCache:
    """Records of what each input key produced, under ``root/<kind>/<key>.json``."""

    root: Path

    def _path(self, kind: str, key: str) -> Path:
        return self.root / kind / f"{key}.json"

    def get(self, kind: str, key: str) -> dict[str, Any] | None:
        """The record of ``key``, or ``None`` if there is none or it is unreadable."""
        path = self._path(kind, key)
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None

    def put(self, kind: str, key: str, record: dict[str, Any]) -> None:
        """Store ``record`` for ``key`` atomically."""
        write_json_atomic(record, self._path(kind, key))


def file_matches(path: Path, size: int | None, sha256: str | None) -> bool:
    """Whether ``path`` exists with the given size and (if given) hash."""
    try:
        if size is not None and path.stat().st_size != size:
            return False
    except OSError:
        return False
    return sha256 is None or sha256_file(path) == sha256
