"""The stimulus builder: a study TOML file -> a complete, reproducible study package.

``build_study`` conducts the stages, and validates every input before it renders anything:

1-2. ``inputs``: parse the study file, list the clip pool, assign clips to roles (``clip_plan``);
   load and trim every clip (``clips``), check the render settings (``render_settings``), load the
   B2F checkpoint and the ARKit converter and resolve every style (``face_models``), draw or check
   the derangements;
3. ``faces``: generate the B2F face of every clip under every style it is needed with, convert to
   ARKit (cached in ``DIR/faces`` by input key);
4. ``render_plan`` + ``render_pool``: render every stimulus that is not up to date (in the
   package, or in the shared cache of ``[build] cache``), in both side orders, in a local process
   pool or on the Dask cluster of ``[build] scheduler`` (``dask_engine``); each result is written
   atomically to ``videos/<sha256>.mp4`` and ``posters/<sha256>.png`` (and the shared cache);
5. ``write_package``: the contact sheet and ``manifest.json`` (atomically), stale files removed.

A rerun with nothing changed renders nothing; a changed input re-renders only the stimuli whose
input key (clip content, checkpoint hashes, style embedding, render settings, condition) changed.
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from b2f.inference.face_generator import FaceGenerator
from study.manifest.model import Manifest
from study.manifest.writer import write_manifest
from study.stimuli.audit_inputs import write_audit_inputs
from study.stimuli.contact_sheet import write_contact_sheet
from study.stimuli.faces import Faces, generate_faces
from study.stimuli.hashing import BuildCache
from study.stimuli.inputs import BuildInputs, validate_inputs
from study.stimuli.parse_build import BuildSettings, resolve_build
from study.stimuli.render_assets import collect_assets
from study.stimuli.render_plan import plan_renders
from study.stimuli.render_pool import Engine, LocalPool, RenderReport, render_all
from study.stimuli.shared_cache import SharedCache
from study.stimuli.stimulus_plan import plan_stimuli
from study.stimuli.write_package import assemble_manifest
from study.stimuli.write_package import prune as prune_stale

logger = logging.getLogger(__name__)


@dataclass
class BuildResult:
    """What a build did.

    Attributes
    ----------
    out_dir, manifest_path, contact_sheet : the package and its main files.
    manifest : the written manifest.
    rendered : videos rendered by this run; reused : videos found up to date.
    faces_generated / faces_reused : B2F faces generated / found in the cache.
    removed : stale files removed from ``videos/`` and ``posters/``.
    elapsed_s : wall time of the build.
    rendered_keys : render keys of the videos received from the engine, in arrival order.
    render : the render stage's report (workers, client time, bytes received).
    settings : the scheduler and shared cache the build used (``None``: local pool, own cache).
    """

    out_dir: Path
    manifest_path: Path
    contact_sheet: Path
    manifest: Manifest
    rendered: int = 0
    reused: int = 0
    faces_generated: int = 0
    faces_reused: int = 0
    removed: int = 0
    elapsed_s: float = 0.0
    rendered_keys: list[str] = field(default_factory=list)
    render: RenderReport = field(default_factory=RenderReport)
    settings: BuildSettings = field(default_factory=BuildSettings)


def _fresh_tmp(out_dir: Path) -> Path:
    """``DIR/.cache/tmp``, emptied of an interrupted build's leftovers."""
    tmp_dir = out_dir / ".cache" / "tmp"
    shutil.rmtree(tmp_dir, ignore_errors=True)
    tmp_dir.mkdir(parents=True)
    return tmp_dir


def _engine(settings: BuildSettings, inputs: BuildInputs, workers: int) -> Engine:
    """The Dask cluster of ``settings.scheduler``, else a local pool of ``workers`` processes."""
    if settings.scheduler is None:
        return LocalPool(workers)
    try:  # lazy: the [cluster] extra, only for a cluster build
        from study.stimuli.dask_engine import DaskEngine
    except ImportError as exc:
        raise ValueError(f"scheduler {settings.scheduler}: dask.distributed is not installed "
                         f"(pip install 'b2f-study[cluster]'): {exc}") from None
    return DaskEngine(settings.scheduler, collect_assets(inputs.render_config))


def build_study(study_toml_path: str | Path, out_dir: str | Path, workers: int = 1, *,
                progress: bool = True, verify: bool = True, prune: bool = True,
                on_validated: Callable[[], None] | None = None,
                generator: FaceGenerator | None = None, scheduler: str | None = None,
                cache: str | None = None, engine: Engine | None = None) -> BuildResult:
    """Build (or bring up to date) the study package described by ``study_toml_path``.

    ``out_dir`` is created if needed and reused incrementally if it exists; ``workers`` render
    processes; ``progress`` shows tqdm bars; ``verify`` re-hashes cached videos before trusting
    them (else size only); ``prune`` removes videos and posters the manifest no longer references;
    ``on_validated`` is called once every input is validated, before anything is generated;
    ``generator`` replaces the ``[model] checkpoint``'s face generator; ``scheduler`` (a Dask
    scheduler address) and ``cache`` (an fsspec URL of a shared video cache) override
    ``$B2F_DASK_SCHEDULER`` / ``$B2F_BUILD_CACHE`` and the study file's ``[build]`` table;
    ``engine`` replaces the engine they choose (``render_pool.Engine``: a wrapped one in a bench).

    Raises ``ValueError`` / ``FileNotFoundError`` for any bad input (naming the file and the key),
    before anything is rendered.
    """
    t0 = time.perf_counter()
    out_dir = Path(out_dir).resolve()
    inputs = validate_inputs(study_toml_path, out_dir, generator)
    settings = resolve_build(inputs.config.build, scheduler, cache)
    shared = SharedCache(settings.cache) if settings.cache else None
    if on_validated is not None:
        on_validated()
    jobs, practice = plan_stimuli(inputs.config, inputs.plan, inputs.derangements)
    logger.info("study %s: %d stimuli (+ practice) in %d experiments", inputs.config.id, len(jobs),
                len(inputs.config.experiments))
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = BuildCache(out_dir / ".cache")
    tmp_dir = _fresh_tmp(out_dir)
    faces = Faces(inputs, out_dir)
    generate_faces([*jobs, practice], faces, progress)
    keys, pending, products = plan_renders([*jobs, practice], inputs, faces, out_dir, cache, verify, shared)
    write_audit_inputs(jobs, inputs, faces, out_dir)
    reused = len(products)
    where = settings.scheduler or f"{workers} local workers"
    logger.info("%d videos up to date, %d to render on %s", reused, len(pending), where)
    report = RenderReport()
    if pending:
        engine = engine if engine is not None else _engine(settings, inputs, workers)
        report = render_all(list(pending.values()), engine, out_dir, cache, progress, shared)
        products.update(report.products)
    by_index = {i: products[keys[i]] for i in range(len(jobs))}
    manifest = assemble_manifest(inputs, jobs, practice, by_index, products[keys[-1]])
    sheet = write_contact_sheet(manifest, out_dir, out_dir / "contact_sheet.png")
    manifest_path = write_manifest(manifest, out_dir)
    removed = prune_stale(out_dir, manifest) if prune else 0
    shutil.rmtree(tmp_dir, ignore_errors=True)
    result = BuildResult(out_dir=out_dir, manifest_path=manifest_path, contact_sheet=sheet,
                         manifest=manifest, rendered=len(pending), reused=reused,
                         faces_generated=faces.generated, faces_reused=faces.reused, removed=removed,
                         elapsed_s=time.perf_counter() - t0, rendered_keys=report.arrivals, render=report,
                         settings=settings)
    logger.info("built %s: %d rendered, %d reused, %d faces generated, in %.1f s", out_dir,
                result.rendered, result.reused, result.faces_generated, result.elapsed_s)
    return result
