"""Stage 5 of a build: the manifest assembled from the products, the versions a package was
built with, and the stale videos and posters removed."""

from __future__ import annotations

import platform
import shutil
import subprocess
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import imageio_ffmpeg

from b2f import __version__
from study.manifest.model import Experiment, Manifest, Practice, Stimulus, StudyInfo
from study.stimuli.clip_plan import experiment_clips
from study.stimuli.clips import clip_record
from study.stimuli.hashing import input_key
from study.stimuli.inputs import BuildInputs
from study.stimuli.render_plan import Product
from study.stimuli.render_settings import character_record
from study.stimuli.stimulus_jobs import StimulusJob
from study.stimuli.system_provenance import system_records
from study.stimuli.systems import manifest_design

#: the libraries whose versions the manifest records
VERSIONED: tuple[str, ...] = ("torch", "numpy", "pyrender", "PyOpenGL", "trimesh", "imageio", "imageio-ffmpeg")


def tool_versions(ffmpeg: str | None = None) -> dict[str, str]:
    """Versions of the toolkit and the libraries a package was built with."""
    out = {"toolkit": __version__, "python": platform.python_version()}
    for dist in VERSIONED:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    exe = ffmpeg or shutil.which("ffmpeg")
    if exe is None:
        try:
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except RuntimeError:
            exe = None
    if exe:
        try:
            first = subprocess.run([exe, "-version"], capture_output=True, text=True, timeout=10).stdout
            out["ffmpeg"] = first.splitlines()[0] if first else "unknown"
        except (OSError, subprocess.SubprocessError):
            out["ffmpeg"] = "unknown"
    return out


def stimulus_id(job: StimulusJob, sha: str) -> str:
    return input_key(pair=job.pair, method_side=job.method_side, video=sha)[:20]


def _stimulus(job: StimulusJob, p: Product) -> Stimulus:
    return Stimulus(
        id=stimulus_id(job, p.sha256), pair=job.pair, experiment=job.experiment, kind=job.kind,
        clip=job.clip, side_a=job.side_a.condition, side_b=job.side_b.condition,
        method_side=job.method_side, baseline=job.baseline, file=f"videos/{p.sha256}.mp4",
        poster=f"posters/{p.sha256}.png", duration_s=p.duration_s, frames=p.frames, fps=p.fps,
        width=p.width, height=p.height, bytes=p.bytes, sha256=p.sha256, expected=job.expected,
        instruction=job.instruction,
    )


def _seeds(inputs: BuildInputs) -> dict[str, int]:
    config = inputs.config
    seeds = {"build": config.seed, "presentation": config.presentation.seed}
    if inputs.derangement_seeds:
        seeds["derangement"] = next(iter(inputs.derangement_seeds.values()))
        seeds.update({f"derangement.{k}": v for k, v in inputs.derangement_seeds.items()})
    if config.clips.synthetic_clips is not None:
        seeds["synthetic_world"] = config.clips.synthetic_seed
    return seeds


def assemble_manifest(inputs: BuildInputs, jobs: list[StimulusJob], practice: StimulusJob,
                      products: dict[int, Product], practice_product: Product) -> Manifest:
    """The manifest of the built package (``products``: by index of ``jobs``)."""
    config = inputs.config
    experiments = [
        Experiment(name=e.name, preset=e.preset, method=e.method, baseline=e.baseline,
                   clips=list(experiment_clips(config, e, inputs.plan)),
                   derangement=inputs.derangements.get(e.name), **manifest_design(e))
        for e in config.experiments
    ]
    stimuli = [_stimulus(job, products[i]) for i, job in enumerate(jobs)]
    pp = practice_product
    practice_rec = Practice(id=stimulus_id(practice, pp.sha256), file=f"videos/{pp.sha256}.mp4",
                            poster=f"posters/{pp.sha256}.png", duration_s=pp.duration_s,
                            frames=pp.frames, width=pp.width, height=pp.height, sha256=pp.sha256,
                            fps=pp.fps, bytes=pp.bytes)
    study = StudyInfo(id=config.id, title=config.title, questions=list(config.questions),
                      scale=list(config.scale), presentation=config.presentation,
                      platforms=config.platforms.to_manifest(),
                      description=config.description, exclude_studies=list(config.exclude_studies),
                      texts=config.texts, pilot=config.pilot)
    return Manifest(study=study, experiments=experiments, stimuli=stimuli, practice=practice_rec,
                    seeds=_seeds(inputs), versions=tool_versions(inputs.render_config.get("ffmpeg")),
                    study_file=config.source_text, contact_sheet="contact_sheet.png",
                    built_at=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    clips={cid: clip_record(c, config, inputs.generator) for cid, c in sorted(inputs.clips.items())},
                    character=character_record(inputs.render_config, config.base_dir),
                    systems=system_records(config, inputs.systems, inputs.converter_sha, inputs.arkit_map_sha))


def prune(out_dir: Path, manifest: Manifest) -> int:
    """Remove the videos and posters the manifest no longer references; how many."""
    keep = {s.file for s in manifest.stimuli} | {s.poster for s in manifest.stimuli if s.poster}
    if manifest.practice is not None:
        keep |= {manifest.practice.file, manifest.practice.poster}
    removed = 0
    for sub in ("videos", "posters"):
        for path in sorted((out_dir / sub).glob("*")):
            if path.is_file() and f"{sub}/{path.name}" not in keep:
                path.unlink()
                removed += 1
    return removed
