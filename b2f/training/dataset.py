"""Training data: 180-frame segments of Motion-X clips, cropped per batch to T in [60, 90].

Clips are read through the data layer (``b2f.mocap.load_any_directory``: Motion-X clips, and
BVH / AMASS files imported on the fly; ``b2f.motion.features.clip_features``) and cut with ``b2f.training.segments.segment_starts`` (hop 60). Every
batch draws one length T ~ U{t_min..t_max} and per sample a start inside its segment; body,
face content and style reference are the same slice, so S = F and U = T (the paper's and the
authors' choice). Batches A and B come from two independent permutations of the segments.
Everything stays in CPU tensors; a rank of a distributed run takes its own share of each batch.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from b2f.mocap.beat2 import MOTION_DIR as BEAT2_MOTION_DIR
from b2f.mocap.beat2 import is_beat2_root
from b2f.mocap.cache import load_any_directory
from b2f.motion.features import face_features, model_body
from b2f.motion.motionx import MotionXClip
from b2f.training.segments import CROP_MAX, HOP, SEGMENT_LEN, segment_starts

log = logging.getLogger(__name__)


def body_input(clip: MotionXClip, kind: str = "features") -> tuple[np.ndarray, np.ndarray]:
    """``(body (T, 144) or (T, 66), face (T, 53))`` of a clip.

    ``kind="smpl_pose"`` (the Table 1 ablation) gives the raw SMPL-X root + body axis-angles.
    """
    return model_body(clip, kind), face_features(clip)


@dataclass
class ClipSet:
    """Whole clips as feature arrays (evaluation, splits)."""

    names: list[str]
    bodies: list[np.ndarray]
    faces: list[np.ndarray]
    paths: list[Path | None] = field(default_factory=list)
    #: per clip, the index of the data folder it was read from (``load_clip_set`` with several)
    sources: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.names)

    def subset(self, keep: list[int]) -> ClipSet:
        return ClipSet([self.names[i] for i in keep], [self.bodies[i] for i in keep],
                       [self.faces[i] for i in keep], [self.paths[i] for i in keep],
                       [self.sources[i] for i in keep] if self.sources else [])


def load_clip_set(data_dir: str | Path | list[str | Path], body_kind: str = "features", min_frames: int = 1,
                  import_cache: str | Path | None = None) -> ClipSet:
    """Features of every readable clip below ``data_dir/motion_data`` (or ``data_dir``; a list of
    folders reads each, clip names must be unique across them).

    Motion-X ``.npy``/``.npz`` clips are read as they are; ``.bvh`` and AMASS ``.npz`` files are
    imported with the default options (``b2f.mocap.load_any_clip``, cached by content hash in
    ``import_cache``, default ``b2f.mocap.cache.default_cache_dir()``). An imported clip's face is
    zero (BVH carries none) except a paired capture's (BEAT2, SMPL-X with expressions). A BEAT2 root
    (:mod:`b2f.mocap.beat2`) is read from its ``smplxflame_30/``.
    """
    roots = [Path(d) for d in data_dir] if isinstance(data_dir, list | tuple) else [Path(data_dir)]
    names, bodies, faces, paths, sources = [], [], [], [], []
    for k, root in enumerate(roots):
        if not root.is_dir():
            raise NotADirectoryError(f"{root}: data directory not found")
        motion = root / "motion_data" if (root / "motion_data").is_dir() else root
        if is_beat2_root(root):  # BEAT2: the SMPL-X + FLAME recordings, read with their faces
            motion = root / BEAT2_MOTION_DIR
        loaded = load_any_directory(motion, min_frames=min_frames, cache_dir=import_cache)
        if not loaded.clips:
            raise ValueError(f"{root}: no readable clips (Motion-X, BVH or AMASS; {len(loaded.errors)} bad files)")
        for clip in loaded.clips:
            if clip.name in names:
                raise ValueError(f"{clip.path}: a clip named {clip.name!r} was already read from another folder")
            b, f = body_input(clip, body_kind)
            names.append(clip.name)
            bodies.append(b)
            faces.append(f)
            paths.append(clip.path)
            sources.append(k)
    return ClipSet(names, bodies, faces, paths, sources)


def split_clips(n: int, holdout: float, seed: int, at_least_one: bool = False) -> tuple[list[int], list[int]]:
    """Deterministic clip-level split of ``n`` clips -> ``(train indices, held-out indices)``.

    ``round(holdout * n)`` clips are held out (a seeded permutation's first ones); with
    ``at_least_one`` (the converter's validation split) at least one when ``n > 1``, none when
    ``n <= 1``.
    """
    if not 0.0 <= holdout < 1.0:
        raise ValueError(f"holdout fraction must be in [0, 1), got {holdout}")
    order = np.random.default_rng(seed).permutation(n)
    k = int(round(holdout * n))
    if at_least_one:
        k = max(1, k) if n > 1 else 0
    return sorted(order[k:].tolist()), sorted(order[:k].tolist())


@dataclass
class Segments:
    """All training segments: ``body (N, 180, Db)``, ``face (N, 180, 53)`` float32 CPU tensors,
    the clip each comes from and its number of real (unpadded) frames ``valid (N,)``."""

    body: torch.Tensor
    face: torch.Tensor
    clip_index: torch.Tensor
    valid: torch.Tensor | None = None

    def __len__(self) -> int:
        return int(self.body.shape[0])


def make_segments(clips: ClipSet, length: int = SEGMENT_LEN, hop: int = HOP, min_frames: int = CROP_MAX) -> Segments:
    """Cut clips into ``length``-frame windows every ``hop`` frames; a clip shorter than ``length``
    but at least ``min_frames`` long (a crop's longest) gives one window padded with its last frame,
    whose crops stay inside the clip's own frames (``Segments.valid``)."""
    bodies, faces, idx, valid = [], [], [], []
    for i, (b, f) in enumerate(zip(clips.bodies, clips.faces, strict=True)):
        for s in segment_starts(len(b), length, hop):
            bodies.append(b[s:s + length])
            faces.append(f[s:s + length])
            idx.append(i)
            valid.append(length)
        if min_frames <= len(b) < length:  # a short clip: one segment, its last frame repeated
            pad = length - len(b)
            bodies.append(np.concatenate([b, np.repeat(b[-1:], pad, 0)]))
            faces.append(np.concatenate([f, np.repeat(f[-1:], pad, 0)]))
            idx.append(i)
            valid.append(len(b))
    if not bodies:
        raise ValueError(f"no clip has {min(length, min_frames)} frames or more: nothing to train on")
    return Segments(torch.from_numpy(np.stack(bodies)), torch.from_numpy(np.stack(faces)),
                    torch.tensor(idx), torch.tensor(valid))


#: a smaller data folder's segments are repeated at most this often by :func:`balance_segments`
MAX_REPEAT = 5


def segment_sources(seg: Segments, clips: ClipSet) -> torch.Tensor:
    """The data folder (``clips.sources``) of each segment, ``(N,)``."""
    src = torch.as_tensor(clips.sources if clips.sources else [0] * len(clips))
    return src[seg.clip_index.long()]


def balance_segments(seg: Segments, sources: torch.Tensor, max_repeat: int = MAX_REPEAT,
                     weights: Sequence[float] | None = None) -> Segments:
    """Repeat the segments of smaller data folders so each folder has about as many as the largest
    (each at most ``max_repeat`` times), so a small real-body world is not drowned by a large
    synthetic one. ``weights`` (one per folder, default all 1) ask for shares in that proportion:
    folder k is brought to about ``weights[k] * max_j(count_j / weights[j])`` segments (so none is
    dropped below its own count; none repeated more than ``max_repeat`` times)."""
    counts = torch.bincount(sources)
    if weights is not None and len(weights) != len(counts):
        raise ValueError(f"{len(weights)} source weights for {len(counts)} data folders")
    if weights is not None and (min(weights) <= 0 or not all(np.isfinite(weights))):
        raise ValueError(f"source weights must be positive: {list(weights)}")
    w = [1.0] * len(counts) if weights is None else [float(x) for x in weights]
    scale = max(n / wk for n, wk in zip(counts.tolist(), w, strict=True))
    rows = []
    for k, n in enumerate(counts.tolist()):
        if n == 0:
            continue
        idx = torch.nonzero(sources == k).flatten()
        rows.append(idx.repeat(max(1, min(max_repeat, int(round(scale * w[k] / n))))))
    keep = torch.cat(rows)
    return Segments(seg.body[keep], seg.face[keep], seg.clip_index[keep],
                    None if seg.valid is None else seg.valid[keep])


@dataclass
class Batch:
    """``body (B, T, Db)``, ``face (B, T, 53)`` = content target, ``style (B, T, 53)`` (= face)."""

    body: torch.Tensor
    face: torch.Tensor
    style: torch.Tensor

    def to(self, device: torch.device | str) -> Batch:
        return Batch(self.body.to(device), self.face.to(device), self.style.to(device))


def collate(seg: Segments, indices: np.ndarray, rng: np.random.Generator, t_min: int = 60,
            t_max: int = 90, t: int | None = None) -> Batch:
    """One T ~ U{t_min..t_max} (or the given ``t``) for the batch, one start per sample;
    S, F, B the same slice."""
    seg_len = seg.body.shape[1]
    t = int(rng.integers(t_min, t_max + 1)) if t is None else t
    if seg.valid is None or bool((seg.valid == seg_len).all()):
        starts = rng.integers(0, seg_len - t + 1, size=len(indices))
    else:  # padded short clips: crops inside their own frames
        starts = rng.integers(0, seg.valid[torch.as_tensor(indices)].numpy() - t + 1)
    rows = torch.as_tensor(indices)[:, None]
    cols = torch.as_tensor(starts)[:, None] + torch.arange(t)[None]
    body = seg.body[rows, cols]
    face = seg.face[rows, cols]
    return Batch(body, face, face.clone())


class PairSampler:
    """Batches A and B from two independent permutations per epoch (paper §4.1).

    Deterministic in ``(seed, step)``, so a resumed run continues the same stream. With
    ``world > 1`` rank r takes rows ``[r*B, (r+1)*B)`` of each global batch of ``world*B``.
    """

    def __init__(self, seg: Segments, batch_size: int, seed: int, rank: int = 0, world: int = 1,
                 t_min: int = 60, t_max: int = 90) -> None:
        n = len(seg)
        self.global_batch = batch_size * world
        if n < self.global_batch:
            raise ValueError(f"{n} segments are fewer than one batch of {self.global_batch}")
        self.seg, self.batch_size, self.seed = seg, batch_size, seed
        self.rank, self.world, self.t_min, self.t_max = rank, world, t_min, t_max
        self.steps_per_epoch = n // self.global_batch

    def _indices(self, epoch: int, which: int, i: int) -> np.ndarray:
        perm = np.random.default_rng([self.seed, epoch, which]).permutation(len(self.seg))
        lo = i * self.global_batch + self.rank * self.batch_size
        return perm[lo:lo + self.batch_size]

    def pair(self, step: int) -> tuple[Batch, Batch]:
        """Batches A and B of optimiser step ``step`` (0-based); both use one length T, so the
        crossed style reference has the content's length (U = T, as in the paper)."""
        epoch, i = divmod(step, self.steps_per_epoch)
        t = int(np.random.default_rng([self.seed, step, 3]).integers(self.t_min, self.t_max + 1))
        out = []
        for which in (0, 1):
            rng = np.random.default_rng([self.seed, step, which, self.rank, 7])
            out.append(collate(self.seg, self._indices(epoch, which, i), rng, self.t_min, self.t_max, t))
        return out[0], out[1]
