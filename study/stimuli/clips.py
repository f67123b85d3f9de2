"""Stage 2a: the study's body clips, loaded (``.bvh`` / AMASS imported on the fly, cached by content
hash and import options in ``DIR/.cache/imports``) and trimmed; their manifest records."""

from __future__ import annotations

import logging
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from b2f.inference.face_generator import FaceGenerator
from b2f.inference.ood import describe
from b2f.mocap.cache import IMPORTER_VERSION, ClipSource, ImportOptions, clip_source, load_any_clip
from b2f.motion.motionx import MotionXClip
from b2f.synth.world import generate_world
from contracts.face import FPS
from study.manifest.model import ClipRecord
from study.stimuli.clip_plan import list_clip_dir
from study.stimuli.config import ClipRef, StudyConfig
from study.stimuli.hashing import input_key

logger = logging.getLogger(__name__)


@dataclass
class LoadedClip:
    """A loaded, trimmed body clip."""

    id: str
    path: Path
    key: str  # content hash of the file + trim (+ import options and importer version)
    root_orient: np.ndarray  # (T, 3)
    body_pose: np.ndarray  # (T, 21, 3)
    trans: np.ndarray  # (T, 3)
    clip: MotionXClip  # trimmed
    source: ClipSource  # the file, its sha256, format and import key

    @property
    def n_frames(self) -> int:
        return int(self.root_orient.shape[0])


def synthetic_pool(config: StudyConfig, out_dir: Path) -> tuple[ClipRef, ...] | None:
    """The synthetic world's clips when the study asks for one (written once into the cache)."""
    if config.clips.synthetic_clips is None:
        return None
    n, seed = config.clips.synthetic_clips, config.clips.synthetic_seed
    seconds = config.clips.synthetic_duration_s
    world = out_dir / ".cache" / "synth" / input_key(clips=n, seed=seed, duration_s=seconds)[:16]
    if not (world / "world.json").is_file():
        logger.info("writing a synthetic world of %d clips (seed %d) to %s", n, seed, world)
        tmp = world.with_name(world.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        generate_world(tmp, n, seed, duration_s=seconds, progress=False)
        shutil.rmtree(world, ignore_errors=True)
        tmp.rename(world)
    return list_clip_dir(world / "motion_data" / "smplx_322")


def import_options(config: StudyConfig) -> ImportOptions:
    """The study's ``[clips.import]`` as the importer's options."""
    o = config.clips.import_options
    return ImportOptions(skeleton=o.skeleton, units=o.units, up=o.up)


def load_body_clip(ref_id: str, path: Path, config: StudyConfig, import_cache: Path) -> LoadedClip:
    """Load (a ``.bvh`` / AMASS file: import, cached in ``import_cache``) and trim one clip."""
    offset = int(round(config.clips.offset_s * FPS))
    duration = config.clips.duration_s
    need = offset + (int(round(duration * FPS)) if duration is not None else 2)
    options = import_options(config)
    clip = load_any_clip(path, import_cache, options)
    source = clip_source(path, options)
    if clip.n_frames < need:
        raise ValueError(f"{path}: clip {ref_id!r} has {clip.n_frames} frames; the study needs "
                         f"{need} ([clips] offset_s = {config.clips.offset_s}, duration_s = {duration})")
    stop = clip.n_frames if duration is None else offset + int(round(duration * FPS))
    clip = clip.slice(offset, stop)
    key_fields: dict[str, Any] = dict(file=source.sha256, start=offset, stop=stop)
    if source.key is not None:  # an import: its options and the importer version matter too
        key_fields["import"] = source.key
    key = input_key(**key_fields)
    return LoadedClip(id=ref_id, path=path, key=key, root_orient=clip.root_orient.astype(np.float32),
                      body_pose=clip.body_pose.astype(np.float32), trans=clip.trans.astype(np.float32),
                      clip=clip, source=source)


def shown_path(path: Path, base_dir: Path) -> str:
    """``path`` relative to ``base_dir`` when inside it, else absolute (POSIX separators)."""
    path = path.resolve()
    try:
        return path.relative_to(base_dir.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def clip_record(clip: LoadedClip, config: StudyConfig, generator: FaceGenerator | None = None) -> ClipRecord:
    """The manifest's ``clips.<id>``: the source file, its hash, format and import options, and
    how far its body lies outside the checkpoint's training bodies (``ood``)."""
    src, options = clip.source, None
    if src.format != "motionx":
        o = config.clips.import_options
        skeleton = o.skeleton
        if skeleton.lower().endswith(".toml"):
            skeleton = shown_path(Path(skeleton), config.base_dir)
        options = {"skeleton": skeleton, "units": o.units, "up": o.up, "importer_version": IMPORTER_VERSION}
    ood = generator.ood(generator.body_input(clip.clip)) if hasattr(generator, "ood") else None
    if ood is not None and ood.out_of_range:
        logger.warning("clip %s (%s): %s; its B2F face may stand still", clip.id, clip.path, describe(ood))
    return ClipRecord(source=shown_path(clip.path, config.base_dir), sha256=src.sha256, format=src.format,
                      import_options=options, ood=None if ood is None else ood.to_dict())
