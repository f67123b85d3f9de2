"""Writing the manifest: validated by the reader first, then written atomically."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from contracts.files import atomic_open
from study.manifest.model import MANIFEST_NAME, Manifest
from study.manifest.reader import manifest_from_dict


def write_json_atomic(data: Any, path: str | Path) -> Path:
    """Write ``data`` as indented UTF-8 JSON to ``path`` atomically (temp file + ``os.replace``)."""
    with atomic_open(path, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=2, ensure_ascii=False)
        fh.write("\n")
    return Path(path)


def write_manifest(manifest: Manifest, package_dir: str | Path) -> Path:
    """Validate ``manifest`` and write ``package_dir/manifest.json`` atomically; return its path."""
    path = Path(package_dir) / MANIFEST_NAME
    data = manifest.to_dict()
    manifest_from_dict(data, source=str(path))  # never write what we could not load back
    return write_json_atomic(data, path)
