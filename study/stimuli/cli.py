"""``b2f study build STUDY.toml --out DIR [--workers N] [--scheduler ADDR] [--cache URL]``: build a
study package (docs/cluster.md for a build on a Dask cluster)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from render.gl import configure, usable_cpus


def build_main(argv: Sequence[str] | None = None) -> int:
    """``b2f study build STUDY.toml --out DIR``."""
    parser = argparse.ArgumentParser(
        prog="b2f study build",
        description="Build (or bring up to date) a study package from a study TOML file: faces, "
                    "videos in both side orders, posters, contact sheet and manifest.json.",
    )
    parser.add_argument("study", type=Path, help="the study file (see docs/study_toml.md)")
    parser.add_argument("--out", type=Path, required=True, help="the package folder to write")
    parser.add_argument("--workers", type=int, default=usable_cpus(),
                        help="local render processes (default: one per usable CPU core; unused with a scheduler)")
    parser.add_argument("--scheduler", default=None, metavar="ADDR",
                        help="render on the Dask cluster of this scheduler (tcp://HOST:8786); default "
                             "$B2F_DASK_SCHEDULER, else [build] scheduler, else a local pool")
    parser.add_argument("--cache", default=None, metavar="URL",
                        help="shared video cache, an fsspec URL or a folder (file:///srv/cache, "
                             "s3://bucket/prefix); default $B2F_BUILD_CACHE, else [build] cache")
    parser.add_argument("--no-verify", action="store_true",
                        help="trust cached videos by size, without re-hashing them")
    parser.add_argument("--keep-stale", action="store_true",
                        help="keep videos no longer referenced by the manifest")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    configure()  # an entry point: choose the headless GL platform before anything imports pyrender
    from study.stimuli.builder import build_study  # lazy: torch and the renderer, only for a build

    result = build_study(args.study, args.out, workers=args.workers, progress=not args.quiet,
                         verify=not args.no_verify, prune=not args.keep_stale, scheduler=args.scheduler,
                         cache=args.cache)
    m = result.manifest
    print(f"study {m.study.id}: {len(m.stimuli)} stimuli + practice in {len(m.experiments)} experiment(s)")
    print(f"rendered {result.rendered}, up to date {result.reused}, faces generated "
          f"{result.faces_generated} (cached {result.faces_reused}), stale files removed {result.removed}")
    print(f"manifest:      {result.manifest_path}")
    print(f"contact sheet: {result.contact_sheet}")
    print(f"time: {result.elapsed_s:.1f} s")
    return 0
