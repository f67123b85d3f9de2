"""``[build]``: where a study's videos are rendered (a Dask scheduler) and cached (a shared store),
and how the command line and the environment override it.

Precedence, highest first: ``--scheduler`` / ``--cache``, then ``$B2F_DASK_SCHEDULER`` /
``$B2F_BUILD_CACHE``, then ``[build] scheduler`` / ``cache``; none means the local process pool and
the package's own cache.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

from study.manifest.fields import Table

SCHEDULER_ENV = "B2F_DASK_SCHEDULER"
CACHE_ENV = "B2F_BUILD_CACHE"


@dataclass(frozen=True)
class BuildSettings:
    """``scheduler``: a Dask scheduler address (``tcp://HOST:8786``); ``cache``: an fsspec URL of
    the shared video cache (``file:///srv/b2f-cache``, ``s3://bucket/b2f``)."""

    scheduler: str | None = None
    cache: str | None = None


def _url(value: str, base_dir: Path) -> str:
    """A URL as given; a plain path resolved against ``base_dir``."""
    if "://" in value:
        return value
    path = Path(value).expanduser()
    return str(path if path.is_absolute() else (base_dir / path).resolve())


def parse_build(table: Table | None, base_dir: Path) -> BuildSettings:
    """``[build]``: ``scheduler`` and ``cache`` (both optional, non-empty strings)."""
    if table is None:
        return BuildSettings()
    values: dict[str, str | None] = {}
    for key in ("scheduler", "cache"):
        value = table.get(key, str, default=None)
        if value is not None and not value.strip():
            raise table.error("must not be empty", key)
        values[key] = value
    table.done()
    if values["scheduler"] is not None and "://" not in values["scheduler"]:
        raise table.error(f"expected an address such as tcp://HOST:8786, got {values['scheduler']!r}",
                          "scheduler")
    cache = None if values["cache"] is None else _url(values["cache"], base_dir)
    return BuildSettings(scheduler=values["scheduler"], cache=cache)


def resolve_build(settings: BuildSettings, scheduler: str | None = None, cache: str | None = None,
                  environ: Mapping[str, str] | None = None) -> BuildSettings:
    """``settings`` overridden by the environment, then by the command line."""
    env = os.environ if environ is None else environ
    out = settings
    if env.get(SCHEDULER_ENV):
        out = replace(out, scheduler=env[SCHEDULER_ENV])
    if env.get(CACHE_ENV):
        out = replace(out, cache=_url(env[CACHE_ENV], Path.cwd()))
    if scheduler:
        out = replace(out, scheduler=scheduler)
    if cache:
        out = replace(out, cache=_url(cache, Path.cwd()))
    return out
