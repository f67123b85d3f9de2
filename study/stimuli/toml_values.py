"""The value helpers the study file's table parsers share: ids, paths, clip lists, clip pairs.

Tables are read with :class:`study.manifest.fields.Table` (the one reader of validated input);
every error is a ``ValueError`` naming the file, the table and the key.
"""

from __future__ import annotations

import re
from pathlib import Path

from b2f.model.embedded import embedded_file
from study.manifest.fields import Table
from study.stimuli.config import ClipRef

_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def ident(table: Table, key: str, value: str) -> str:
    if not _ID_RE.match(value):
        raise table.error(f"{value!r} must be letters, digits, '_', '-' or '.'", key)
    return value


def resolve_path(table: Table, key: str, value: str) -> Path:
    if not value.strip():
        raise table.error("empty path", key)
    p = Path(value).expanduser()
    return p if p.is_absolute() else (table.source.parent / p)


def default_or_path(table: Table, key: str, named: dict[str, str] | None = None) -> Path | None:
    """``"default"`` -> ``None`` (the embedded file); a name of ``named`` (an embedded file, such as
    the ``captured`` B2F checkpoint) -> that file; anything else a path."""
    value = table.get(key, str, default="default")
    if value == "default":
        return None
    if named is not None and value in named:
        return embedded_file(named[value])
    return resolve_path(table, key, value)


def clip_list(table: Table, key: str) -> tuple[ClipRef, ...]:
    """``key = ["a.npy", {path = "b.npy", id = "walk"}]`` -> clip refs (ids from file stems)."""
    raw = table.get(key, list)
    out = []
    for i, item in enumerate(raw):
        if isinstance(item, str):
            path = resolve_path(table, f"{key}[{i}]", item)
            out.append(ClipRef(ident(table, f"{key}[{i}]", path.stem), path))
        else:
            t = Table(item, f"{table.name}.{key}[{i}]", table.source)
            path = resolve_path(t, "path", t.get("path", str))
            cid = ident(t, "id", t.get("id", str, default=path.stem))
            t.done()
            out.append(ClipRef(cid, path))
    return tuple(out)


def clip_ids(table: Table, key: str = "clips") -> tuple[str, ...] | None:
    """An optional non-empty list of distinct clip ids (an experiment's ``clips``)."""
    clips = table.get(key, list, default=None)
    if clips is None:
        return None
    if not clips or not all(isinstance(c, str) for c in clips) or len(set(clips)) != len(clips):
        raise table.error("expected a non-empty list of distinct clip ids", key)
    return tuple(clips)


def clip_pairs(table: Table, key: str = "derangement") -> dict[str, str] | None:
    """An optional table of clip id = clip id (an experiment's fixed ``derangement``)."""
    der = table.get(key, dict, default=None)
    if der is None:
        return None
    if not all(isinstance(v, str) for v in der.values()):
        raise table.error("expected a table of clip id = clip id", key)
    return dict(der)


def count_or_paths(table: Table, key: str, default: int) -> tuple[int, tuple[ClipRef, ...]]:
    """``key = N`` (N clips from the pool) or ``key = [paths...]`` (explicit clips)."""
    if not table.has(key):
        table.seen.add(key)
        return default, ()
    if isinstance(table.data[key], list):
        refs = clip_list(table, key)
        return len(refs), refs
    n = table.get(key, int)
    if n < 0:
        raise table.error(f"must be >= 0, got {n}", key)
    return n, ()

