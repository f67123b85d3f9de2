"""A content-hash cache of rendered videos on a shared store (any fsspec URL: ``file://``, ``s3://``
through s3fs, ...), so a build on another machine, or after a crash, renders only what is missing.

Layout under the URL::

    blobs/<sha256>.mp4      the video, named by its content hash
    blobs/<sha256>.png      its poster
    videos/<key>.json       the record of render input key ``key`` (``render_plan.Product``'s fields)

Blobs are written before the record, each write atomic (a local store writes a temporary file
and renames it; an object store's put is atomic), so a record always names blobs that exist.
Two builds racing on one cache write the same names: a blob's name is its content, and a record
of either build names complete blobs. A reader checks a blob's hash before using it, so a damaged
blob is treated as missing and rendered again.
"""

from __future__ import annotations

import hashlib
import json
import logging
import uuid
from dataclasses import asdict
from pathlib import Path
from typing import Any

import fsspec
from fsspec.implementations.local import LocalFileSystem

from contracts.files import atomic_write_bytes

logger = logging.getLogger(__name__)


class SharedCache:
    """The rendered videos' cache at ``url`` (created if missing)."""

    def __init__(self, url: str, **storage_options: Any) -> None:
        try:
            self.fs, self.root = fsspec.core.url_to_fs(url, **storage_options)
        except (ImportError, ValueError) as exc:
            raise ValueError(f"shared cache {url}: {exc}") from None
        self.url = url
        self.root = self.root.rstrip("/")
        try:
            self.fs.makedirs(f"{self.root}/blobs", exist_ok=True)
            self.fs.makedirs(f"{self.root}/videos", exist_ok=True)
        except OSError as exc:
            raise ValueError(f"shared cache {url}: cannot create it ({exc})") from None

    def _write(self, path: str, data: bytes) -> None:
        if isinstance(self.fs, LocalFileSystem):  # temporary file + rename: atomic on one filesystem
            tmp = f"{path}.{uuid.uuid4().hex[:12]}.tmp"
            self.fs.pipe_file(tmp, data)
            self.fs.mv(tmp, path)
        else:  # an object store's put replaces the object whole
            self.fs.pipe_file(path, data)

    def _read(self, path: str) -> bytes | None:
        try:
            return self.fs.cat_file(path)
        except (FileNotFoundError, OSError):
            return None

    def record(self, key: str) -> dict[str, Any] | None:
        """The record of ``key``, or ``None``."""
        data = self._read(f"{self.root}/videos/{key}.json")
        try:
            return None if data is None else json.loads(data)
        except ValueError:
            return None

    def fetch(self, key: str, video: Path, poster: Path) -> dict[str, Any] | None:
        """Copy ``key``'s video and poster to ``video`` / ``poster`` (atomically) and return its
        record; ``None`` when the cache lacks it or its video is not what the record says."""
        rec = self.record(key)
        if rec is None or "sha256" not in rec:
            return None
        sha = rec["sha256"]
        mp4 = self._read(f"{self.root}/blobs/{sha}.mp4")
        png = self._read(f"{self.root}/blobs/{sha}.png")
        if mp4 is None or png is None or hashlib.sha256(mp4).hexdigest() != sha:
            logger.warning("shared cache %s: the video of %s is missing or damaged; rendering it", self.url, key)
            return None
        atomic_write_bytes(poster, png)
        atomic_write_bytes(video, mp4)
        return rec

    def put(self, product: Any, video: bytes, poster: bytes) -> None:
        """Store a rendered ``product`` (a ``render_plan.Product``) with its bytes: blobs first,
        then the record."""
        sha = product.sha256
        for suffix, data in ((".png", poster), (".mp4", video)):
            path = f"{self.root}/blobs/{sha}{suffix}"
            if not (self.fs.exists(path) and self.fs.size(path) == len(data)):
                self._write(path, data)
        record = json.dumps(asdict(product), sort_keys=True, indent=1).encode()
        self._write(f"{self.root}/videos/{product.key}.json", record)
