"""The one reader of validated input: a mapping read key by key, every error naming its place.

Both inputs of a study go through it: the study TOML file (:class:`Table`, locations such as
``[clips] main``) and the manifest JSON (:class:`Fields`, locations such as ``stimuli[3].sha256``).
Every error is a ``ValueError`` ``"<file>: <location>: <problem>"``. Standard library only.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import Any

Types = type | tuple[type, ...]


def _tuple(types: Types) -> tuple[type, ...]:
    return types if isinstance(types, tuple) else (types,)


def is_sha256(value: str) -> bool:
    """64 lowercase hex digits."""
    return len(value) == 64 and all(c in "0123456789abcdef" for c in value)


class Fields:
    """A JSON object read key by key; ``name`` is its dotted path (``""`` at the top).

    ``get`` checks the type (``bool`` is never an ``int``; an ``int`` is read as a ``float`` where a
    float is accepted); ``done`` rejects the keys nobody asked for (used where unknown keys are
    errors: the study TOML).
    """

    #: what a non-mapping value was expected to be, and the problem of a missing required key
    KIND = "an object"
    MISSING = "missing"

    def __init__(self, data: Any, name: str, source: str | Path):
        self.source, self.name = source, name
        if not isinstance(data, Mapping):
            raise self.error(f"expected {self.KIND}, got {type(data).__name__}")
        self.data: dict[str, Any] = dict(data)
        self.seen: set[str] = set()

    # --- locations and errors ----------------------------------------------------------------
    def path(self, key: str) -> str:
        """The dotted path of ``key`` (or ``key[i]``) inside this mapping."""
        return f"{self.name}.{key}" if self.name else key

    def where(self, key: str | None = None) -> str:
        """The location shown in errors: ``name.key``."""
        return self.path(key) if key is not None else self.name

    def error(self, problem: str, key: str | None = None) -> ValueError:
        return ValueError(f"{self.source}: {self.where(key)}: {problem}")

    # --- reading -------------------------------------------------------------------------------
    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, types: Types, default: Any = ..., nullable: bool = False) -> Any:
        """``data[key]`` of one of ``types``; ``default`` when absent (else an error);
        ``None`` passes when ``nullable``."""
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self.error(self.MISSING, key)
            return default
        value = self.data[key]
        if value is None and nullable:
            return None
        types_t = _tuple(types)
        if float in types_t and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, types_t) or (isinstance(value, bool) and bool not in types_t):
            want = " or ".join(t.__name__ for t in types_t)
            raise self.error(f"expected {want}, got {type(value).__name__} {value!r:.60}", key)
        return value

    def child(self, value: Any, key: str) -> Fields:
        """``value`` (found at ``key`` of this mapping, e.g. ``"clips[2]"``) read the same way."""
        return type(self)(value, self.path(key), self.source)

    def sub(self, key: str, required: bool = False) -> Any:
        """The mapping at ``key`` (``None`` when absent and not ``required``)."""
        if key not in self.data and not required:
            self.seen.add(key)
            return None
        return self.child(self.get(key, dict), key)

    def done(self) -> None:
        """Reject every key no ``get`` / ``sub`` asked for."""
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            raise self.error(f"unknown key {unknown[0]!r} (known keys: {', '.join(sorted(self.seen))})")

    # --- typed values --------------------------------------------------------------------------
    def text(self, key: str, **kw: Any) -> str:
        """A string; a required one must not be blank."""
        value = self.get(key, str, **kw)
        if value is not None and not value.strip() and kw.get("default", ...) is ...:
            raise self.error("must not be empty", key)
        return value

    def integer(self, key: str, minimum: int | None = None, **kw: Any) -> int:
        value = self.get(key, int, **kw)
        if value is not None and minimum is not None and value < minimum:
            raise self.error(f"must be >= {minimum}, got {value}", key)
        return value

    def number(self, key: str, **kw: Any) -> float:
        """A number >= 0 (as a float)."""
        value = self.get(key, (int, float), **kw)
        if value is not None and not value >= 0:
            raise self.error(f"must be a number >= 0, got {value!r}", key)
        return None if value is None else float(value)

    def sha256(self, key: str) -> str:
        value = self.text(key)
        if not is_sha256(value):
            raise self.error(f"expected 64 lowercase hex digits, got {value!r}", key)
        return value

    def rel_path(self, key: str, nullable: bool = False) -> str:
        """A POSIX path inside the package (no ``..``, not absolute, no leading dot)."""
        value = self.get(key, str, nullable=nullable)
        if value is None:
            return None
        p = PurePosixPath(value)
        if not value or p.is_absolute() or ".." in p.parts or "\\" in value or value.startswith("."):
            raise self.error(f"must be a relative path inside the package, got {value!r}", key)
        return value

    def str_map(self, key: str, **kw: Any) -> dict[str, str] | None:
        """An object of strings (``None`` when absent with ``default=None``)."""
        raw = self.get(key, dict, **kw)
        if raw is None:
            return None
        for k, v in raw.items():
            if not isinstance(v, str):
                raise self.error(f"expected str, got {type(v).__name__}", f"{key}.{k}")
        return dict(raw)

    def str_list(self, key: str) -> list[str]:
        """An optional list of non-empty strings (``[]`` when absent)."""
        value = self.get(key, list, default=[])
        if not all(isinstance(v, str) and v for v in value):
            raise self.error("expected a list of non-empty strings", key)
        return list(value)


class Table(Fields):
    """A TOML table of the study file: locations read ``[name] key`` (``top level`` at the top)."""

    KIND = "a table"
    MISSING = "missing (required)"

    def where(self, key: str | None = None) -> str:
        where = f"[{self.name}]" if self.name else "top level"
        return where if key is None else f"{where} {key}"
