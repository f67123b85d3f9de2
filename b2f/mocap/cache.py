"""``load_any_clip``: any supported motion file as a Motion-X clip, imports cached by content hash.

Also the folder scan every clip consumer uses (:func:`find_motion_files`, :func:`load_any_directory`)
and the provenance a study manifest records per clip (:func:`clip_source`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2f.mocap.amass import is_amass
from b2f.mocap.importer import import_motion_info
from b2f.motion.captured_face import is_capture_file
from b2f.motion.motionx import DirectoryLoad, MotionXClip, load_clip, save_clip
from contracts.files import atomic_write_text, sha256_file

logger = logging.getLogger(__name__)

#: bump when the importer's output changes, so old cache entries are not reused
IMPORTER_VERSION = 3  # 2: twist carried from the parent (Bandai heads), cgspeed units, leg-length fallback;
# 3: a paired capture's face (jaw, expressions, eyes; BEAT2) imported with the body
CACHE_ENV = "B2F_CACHE_DIR"
#: file suffixes a clip folder is scanned for: Motion-X ``.npy``/``.npz``, AMASS ``.npz``, ``.bvh``
MOTION_SUFFIXES = (".npy", ".npz", ".bvh")


@dataclass(frozen=True)
class ImportOptions:
    """The options of an on-the-fly import (those of :func:`b2f.mocap.import_motion` that a clip
    consumer may set; output always 30 fps, whole clip, leading rest frame dropped).

    ``skeleton`` is ``auto``, a convention name or a mapping ``.toml`` path (its **content** enters
    the cache key); ``units`` ``auto|m|cm|inch``; ``up`` ``auto|y|z``.
    """

    skeleton: str = "auto"
    units: str = "auto"
    up: str = "auto"

    def key_fields(self) -> dict[str, str]:
        """The options as they enter the cache key (a mapping TOML by its content hash)."""
        skeleton = self.skeleton
        if skeleton.lower().endswith(".toml"):
            path = Path(skeleton)
            if not path.is_file():
                raise FileNotFoundError(f"{path}: skeleton mapping TOML not found")
            skeleton = f"toml:{sha256_file(path)}"
        return {"skeleton": skeleton, "units": self.units, "up": self.up}

    def to_dict(self) -> dict[str, str]:
        return {"skeleton": self.skeleton, "units": self.units, "up": self.up}


@dataclass(frozen=True)
class ClipSource:
    """Where a clip came from: ``source`` file, its content ``sha256``, ``format``
    (``motionx``, ``bvh`` or ``amass``) and, for an import, the cache ``key`` it was stored under."""

    source: Path
    sha256: str
    format: str
    key: str | None = None


def default_cache_dir() -> Path:
    """``$B2F_CACHE_DIR/imports``, else ``$XDG_CACHE_HOME/b2f/imports``, else ``~/.cache/b2f/imports``
    (read when called, not at import time)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]) / "imports"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "b2f" / "imports"


def _npz_keys(path: Path) -> list[str]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return list(z.files)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: unreadable .npz ({type(exc).__name__}: {exc})") from None


def needs_import(path: str | Path) -> bool:
    """Whether ``path`` is a BVH or AMASS file (imported), not a Motion-X clip (read as is)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return True
    return suffix == ".npz" and path.is_file() and is_amass(_npz_keys(path))


def motion_format(path: str | Path) -> str:
    """``bvh``, ``amass`` or ``motionx`` (anything else is read, and refused, by ``load_clip``)."""
    path = Path(path)
    if path.suffix.lower() == ".bvh":
        return "bvh"
    return "amass" if needs_import(path) else "motionx"


def cache_key(sha256: str, options: ImportOptions | None = None) -> str:
    """Cache entry name of a source with content hash ``sha256`` imported with ``options``:
    ``<sha256>-<options hash, 12 hex>-v<importer version>``."""
    fields = (options or ImportOptions()).key_fields()
    opt = hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:12]
    return f"{sha256}-{opt}-v{IMPORTER_VERSION}"


def clip_source(path: str | Path, options: ImportOptions | None = None) -> ClipSource:
    """The provenance of the clip file ``path`` (its content hash; the cache key for an import)."""
    path = Path(path)
    fmt = motion_format(path)
    sha = sha256_file(path)
    return ClipSource(path, sha, fmt, None if fmt == "motionx" else cache_key(sha, options))


def _cached_import(entry: Path, source: Path) -> MotionXClip | None:
    """The cached import ``entry`` of ``source`` (its captured face included), or ``None``."""
    if not entry.is_file():
        return None
    try:
        cached = load_clip(entry)
    except ValueError as exc:
        logger.warning("ignoring a bad cache entry: %s", exc)
        return None
    logger.info("%s: imported clip from cache %s", source, entry)
    clip = MotionXClip.from_array(cached.to_array(), name=source.stem, path=source)
    clip.capture = cached.capture
    return clip


def load_any_clip(path: str | Path, cache_dir: str | Path | None = None,
                  options: ImportOptions | None = None, min_frames: int = 1) -> MotionXClip:
    """Read a body clip from any supported file, importing BVH and AMASS on the fly.

    Contract
    --------
    * ``.npy`` ``(T, 322)`` or ``.npz`` with Motion-X keys: read by :func:`b2f.motion.motionx.load_clip`
      (no cache involved).
    * ``.bvh`` or AMASS ``.npz`` (keys ``poses`` and ``trans``): imported by
      :func:`b2f.mocap.import_motion` with ``options`` (default: auto skeleton, units and up axis;
      always 30 fps, whole clip, leading rest frame dropped). The result is cached as
      ``<cache_dir>/<cache_key>.npy`` plus a ``.json`` sidecar (``source``, ``sha256``,
      ``importer_version``, ``options``, the import's findings); the key (:func:`cache_key`) is the
      file's **content** hash, the options (a mapping TOML by its content) and the importer
      version, so a renamed or copied file hits the cache and an edited one, other options or a
      newer importer miss it. A cache that cannot be written is logged and skipped.
    * The returned clip's ``name`` is the source's stem and ``path`` the **source** file (not the
      cache entry), so callers can record the source; its hash is
      ``contracts.files.sha256_file(clip.path)`` (the cache key's first part).
    * Errors: ``FileNotFoundError`` for a missing file, one-line ``ValueError`` naming the file for
      anything unreadable or unimportable (as :func:`b2f.motion.motionx.load_clip` and
      :func:`b2f.mocap.import_motion`).

    Parameters
    ----------
    path : the clip or motion file.
    cache_dir : where imports are cached; default :func:`default_cache_dir` (a study build
        passes its package's ``.cache/imports``).
    options : import options (:class:`ImportOptions`); ignored for Motion-X files.
    min_frames : fewer frames (after the import) is a ``ValueError``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such clip file")
    if not needs_import(path):
        return load_clip(path, min_frames=min_frames)
    options = options or ImportOptions()
    sha = sha256_file(path)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    entry = cache / f"{cache_key(sha, options)}.npy"
    clip = _cached_import(entry, path)
    if clip is None:
        clip, info = import_motion_info(path, options.skeleton, units=options.units, up=options.up)
        try:
            save_clip(clip, entry)
            sidecar = {"source": str(path), "sha256": sha, "importer_version": IMPORTER_VERSION,
                       "options": options.to_dict(), **info.to_dict()}
            atomic_write_text(entry.with_suffix(".json"), json.dumps(sidecar, indent=1) + "\n")
        except OSError as exc:
            logger.warning("%s: could not cache the import in %s (%s)", path, cache, exc)
    if clip.n_frames < min_frames:
        raise ValueError(f"{path}: clip has {clip.n_frames} frames after import, at least {min_frames} needed")
    return clip


def load_face_clip(path: str | Path, cache_dir: str | Path | None = None) -> MotionXClip:
    """A clip whose face is its own, for a style reference: a Motion-X clip as it is, or a paired
    body + face capture (BEAT2, SMPL-X with expressions) imported with its face.

    Raises ``ValueError`` naming the file for a BVH or body-only file (no face to take a style from).
    """
    path = Path(path)
    clip = load_any_clip(path, cache_dir)
    if needs_import(path) and clip.capture is None:
        raise ValueError(f"{path}: a BVH / body-only motion file carries no face to take a style from; give a "
                         "Motion-X clip with a face, a paired capture with its face (BEAT2 .npz) or an embedding")
    return clip


def find_motion_files(root: str | Path) -> list[Path]:
    """All clip files below ``root`` (:data:`MOTION_SUFFIXES`, any case; sorted; hidden files and
    folders skipped)."""
    root = Path(root)
    if not root.is_dir():
        raise NotADirectoryError(f"{root}: not a directory")
    return sorted(
        p for p in root.rglob("*")
        if p.suffix.lower() in MOTION_SUFFIXES and p.is_file() and not is_capture_file(p)
        and not any(part.startswith(".") for part in p.relative_to(root).parts)
    )


def load_any_directory(root: str | Path, min_frames: int = 1, cache_dir: str | Path | None = None,
                       options: ImportOptions | None = None) -> DirectoryLoad:
    """:func:`b2f.motion.motionx.load_directory` for every supported file (:func:`find_motion_files`):
    Motion-X clips read, BVH and AMASS imported through :func:`load_any_clip` (cached). Bad files
    are skipped, logged and listed in ``errors``."""
    result = DirectoryLoad()
    for p in find_motion_files(root):
        try:
            result.clips.append(load_any_clip(p, cache_dir, options, min_frames=min_frames))
        except (ValueError, OSError) as exc:
            logger.warning("skipping %s", exc)
            result.errors.append((p, str(exc)))
    logger.info("loaded %d clips from %s (%d skipped)", len(result.clips), root, len(result.errors))
    return result
