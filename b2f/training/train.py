"""Training loop for B2F (single process, or DistributedDataParallel under ``torchrun``).

Per step (paper §4): batches A and B from two orders; one update on A (with B's style for the
cross terms), then a fresh forward and one update on B (with A's style). Python use::

    from b2f.training.train import TrainConfig, train
    ckpt = train(TrainConfig(data="world/", out="runs/tiny", preset="tiny", steps=600))

Outputs in ``out``: ``log.csv`` (every loss term of every update), ``step_NNNNNN.pt`` every
``ckpt_every`` steps, ``last.pt`` (with the optimizer and the random state, for ``resume``; also
every ``ckpt_minutes``) and ``final.pt`` (weights only). A resumed run continues exactly: the sampler
is a function of ``(seed, step)`` and the checkpoint restores the torch random state (dropout,
Gumbel noise), so its next step equals the uninterrupted run's.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.distributed as dist
from torch import nn
from tqdm import tqdm

from b2f.model import B2F
from b2f.model.checkpoint import load_checkpoint, load_weights, save_checkpoint
from b2f.model.config import B2FConfig, config_from_dict, make_config
from b2f.model.embedded import resolve_b2f_checkpoint
from b2f.training.dataset import (
    ClipSet,
    PairSampler,
    Segments,
    balance_segments,
    load_clip_set,
    make_segments,
    segment_sources,
)
from b2f.training.graft import can_graft_rest_face, graft_rest_face
from b2f.training.losses import LossTerms
from b2f.training.objective import Objective, lr_factor
from b2f.training.split import clip_groups, dataset_split, split_groups

log = logging.getLogger(__name__)

LOG_FIELDS = ["step", "update", "epoch", "lr", "total", "recon", "recon_expr", "recon_jaw", "align",
              "kl", "consi_content", "consi_style", "cross_content", "cross_style", "motion", "w_kl", "w_jaw",
              "seconds"]


@dataclass
class TrainConfig:
    """What to train and for how long (``steps`` wins over ``epochs``; one step = A + B update)."""

    data: str | Path | list[str | Path]  # one folder, or several read together
    out: str | Path
    preset: str = "tiny"
    variant: str = "fixed"
    ablation: str = "none"
    steps: int | None = None
    epochs: float | None = None
    resume: bool = False
    seed: int = 0
    holdout: float = 0.1
    ckpt_every: int = 500
    device: str = "cpu"
    overrides: dict = field(default_factory=dict)
    progress_bar: bool = True
    #: stop after this many seconds (the final checkpoint records the steps done)
    time_limit_s: float | None = None
    #: fine-tune: start from this checkpoint's configuration and weights (and its body/face
    #: statistics, so the network keeps its input units) instead of a seeded initialisation;
    #: ``preset``/``variant``/``ablation`` are then taken from it and ``overrides`` applied on top
    init_from: str | Path | None = None
    #: fine-tune on new body data: recompute the body statistics from this run's training clips
    #: (with the floor of ``B2F.set_body_stats``) instead of keeping the checkpoint's
    refit_body_stats: bool = False
    #: several data folders: each gets about the same share of the segments (a smaller folder's
    #: repeated, at most ``b2f.training.dataset.MAX_REPEAT`` times) and of the body statistics
    balance_sources: bool = False
    #: with ``balance_sources``: each folder's share of the segments in this proportion (one weight
    #: per ``data`` folder, in order), e.g. ``(2, 1, 1)`` for half procedural; default equal shares
    source_weights: tuple[float, ...] | None = None
    #: what ``holdout`` holds out whole (``b2f.training.split``): ``source`` (a captured take with
    #: all its augmented copies), ``cell`` (a content x style cell), ``actor``, or ``clip``
    holdout_by: str = "source"
    #: also write ``last.pt`` whenever this many minutes passed since the last checkpoint
    ckpt_minutes: float | None = None


def _dist_info() -> tuple[int, int]:
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        if not dist.is_initialized():
            dist.init_process_group("gloo" if not torch.cuda.is_available() else "nccl")
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def build_model(cfg: B2FConfig, seed: int) -> B2F:
    torch.manual_seed(seed)
    return B2F(cfg)


def body_kind_of(cfg: B2FConfig) -> str:
    """The body input a configuration trains on: ``"smpl_pose"`` for the Table 1 ablation, else
    ``"features"`` (recorded in the checkpoint's ``extra["body_kind"]``)."""
    return "smpl_pose" if cfg.ablation == "smpl_pose_input" else "features"


@dataclass
class TrainRun:
    """Everything a training run holds between its stages (see :func:`train`)."""

    tc: TrainConfig
    out: Path
    rank: int
    world: int
    device: torch.device
    cfg: B2FConfig
    clips: ClipSet
    train_idx: list[int]
    held_idx: list[int]
    sampler: PairSampler
    total: int
    model: B2F
    opt: torch.optim.Optimizer
    face_mean: torch.Tensor
    #: the group key of every clip (``b2f.training.split``), in ``clips`` order
    groups: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    #: training seconds of the stages before a resume, and when this process started training
    seconds_before: float = 0.0
    t_start: float = field(default_factory=time.perf_counter)

    def save(self, path: Path, step: int, with_optimizer: bool = True) -> Path:
        """A checkpoint of the model at ``step``; ``with_optimizer`` adds the optimizer and the torch
        random state (what ``resume`` needs to continue exactly)."""
        extra = {**self.extra, "steps_done": step,
                 "train_seconds": round(self.seconds_before + time.perf_counter() - self.t_start, 1)}
        if with_optimizer:
            extra["rng"] = rng_state()
        return save_checkpoint(path, kind="b2f", model=self.model.state_dict(), model_config=self.cfg.to_dict(),
                               optimizer=self.opt.state_dict() if with_optimizer else None, step=step,
                               extra=extra)


def rng_state() -> dict:
    """The torch random state of this process (CPU, and every CUDA device when there is one)."""
    state = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    """Restore :func:`rng_state` (the CUDA part where CUDA is available)."""
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def setup_run(tc: TrainConfig) -> TrainRun:
    """Data, split, segments, sampler, the seeded model (with its body statistics) and the optimizer.

    Raises ``FileExistsError`` if ``out`` holds a run and ``resume`` is False.
    """
    out = Path(tc.out)
    rank, world = _dist_info()
    device = torch.device(tc.device if tc.device != "cuda" else f"cuda:{rank % max(1, torch.cuda.device_count())}")
    if (out / "last.pt").exists() and not tc.resume:
        raise FileExistsError(f"{out}: already holds a run (use resume)")
    init = load_checkpoint(resolve_b2f_checkpoint(tc.init_from), kind="b2f") if tc.init_from is not None else None
    cfg = run_config(tc, init)
    clips = load_clip_set(tc.data, body_kind_of(cfg))
    groups = clip_groups(clips.names, clips.paths, tc.holdout_by)
    if tc.holdout_by == "split":  # the data set's own split (BEAT2's train_test_split.csv)
        train_idx, held_idx = dataset_split(clips.names, clips.paths)
    else:
        train_idx, held_idx = split_groups(groups, tc.holdout, tc.seed)
    train_clips = clips.subset(train_idx)
    seg = make_segments(train_clips)
    sources = segment_sources(seg, train_clips)
    stats_seg, stats_weight = seg, None  # the statistics weigh each folder, not its repeats
    if tc.balance_sources and int(sources.max()) > 0:
        counts = torch.bincount(sources).float()
        stats_weight = 1.0 / counts[sources]  # each folder's segments weigh the same in total
        seg = balance_segments(seg, sources, weights=tc.source_weights)
        log.info("balanced %d data folders: %s segments -> %d", len(counts), counts.long().tolist(), len(seg))
    sampler = PairSampler(seg, cfg.batch_size, tc.seed, rank, world, cfg.t_min, cfg.t_max)
    total = tc.steps if tc.steps is not None else max(1, int(round((tc.epochs or 1.0) * sampler.steps_per_epoch)))

    model = build_model(cfg, tc.seed)
    faces = seg.face.reshape(-1, seg.face.shape[-1])
    if init is not None:  # fine-tuning keeps the checkpoint's weights and statistics
        if can_graft_rest_face(init, model):
            graft_rest_face(model, init, tc.init_from)
        else:
            load_weights(model, init, tc.init_from)
        log.info("fine-tuning from %s (step %s)", tc.init_from, init.get("step"))
    if cfg.normalize_body and (init is None or tc.refit_body_stats):
        model.set_body_stats(*body_stats(stats_seg, stats_weight))
    if init is None:
        if cfg.normalize_face:
            model.set_face_stats(faces.mean(0), faces.std(0))
    face_mean = faces.mean(0)
    model.to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    return TrainRun(tc, out, rank, world, device, cfg, clips, train_idx, held_idx, sampler, total, model,
                    opt, face_mean, groups)


def body_stats(seg: Segments, weight: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-feature mean and std ``(Db,)`` of the training segments' real (unpadded) frames,
    each segment weighted by ``weight (N,)`` (default: equally)."""
    n, t = seg.body.shape[:2]
    valid = seg.valid if seg.valid is not None else torch.full((n,), t)
    keep = (torch.arange(t)[None, :] < valid[:, None]).double()  # (N, T)
    w = keep * (torch.ones(n, dtype=torch.float64) if weight is None else weight.double())[:, None]
    w = w / w.sum()
    x = seg.body.double()
    mean = torch.einsum("nt,ntd->d", w, x)
    var = torch.einsum("nt,ntd->d", w, (x - mean) ** 2)
    return mean.float(), var.sqrt().float()


def run_config(tc: TrainConfig, init: dict | None = None) -> B2FConfig:
    """The run's configuration: preset/variant/ablation plus overrides, or, when fine-tuning, the
    initial checkpoint's own configuration plus the overrides (so its network is rebuilt as it was).

    Raises ``ValueError`` for an unknown field.
    """
    if init is None:
        return make_config(tc.preset, tc.variant, tc.ablation, **tc.overrides)
    try:
        return dataclasses.replace(config_from_dict(init["model_config"]), **tc.overrides)
    except TypeError as exc:
        raise ValueError(f"{tc.init_from}: cannot apply the overrides {sorted(tc.overrides)} ({exc})") from None


def resume_run(run: TrainRun) -> int:
    """Load ``out/last.pt`` into the model, the optimizer and the random state when resuming;
    returns the start step.

    Raises ``ValueError`` when the checkpoint was trained with another configuration or on another
    split of the clips.
    """
    tc, out = run.tc, run.out
    if not (tc.resume and (out / "last.pt").exists()):
        return 0
    path = out / "last.pt"
    ck = load_checkpoint(path, kind="b2f")
    if ck["model_config"] != run.cfg.to_dict():
        raise ValueError(f"{path}: was trained with another configuration")
    extra = ck.get("extra", {})
    names = [run.clips.names[i] for i in run.train_idx]
    if "train_clips" in extra and extra["train_clips"] != names:
        raise ValueError(f"{path}: was trained on another split of the clips (other data, --holdout or --seed)")
    if extra.get("total_steps", run.total) != run.total:  # extending a run: its rate schedule is stretched
        log.warning("%s: a run of %s steps resumed for %d: the learning-rate schedule differs from the "
                    "uninterrupted run's", path, extra["total_steps"], run.total)
    load_weights(run.model, ck, path)
    run.opt.load_state_dict(ck["optimizer"])
    if "rng" in extra:
        set_rng_state(extra["rng"])
    else:
        log.warning("%s holds no random state: the resumed run's dropout and noise differ", path)
    run.seconds_before = float(extra.get("train_seconds", 0.0))
    start = int(ck["step"])
    log.info("resuming %s at step %d", out, start)
    return start


def _plain(v: object) -> object:
    """A TrainConfig value as a checkpoint-safe plain value (paths as strings)."""
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return str(v) if isinstance(v, Path) else v


def _run_extra(run: TrainRun) -> dict:
    """The checkpoint's ``extra``: body kind, face mean, the split, the training settings."""
    tc, cfg, clips = run.tc, run.cfg, run.clips
    keys = list(dict.fromkeys(run.groups))
    index = {k: i for i, k in enumerate(keys)}
    extra = {"body_kind": body_kind_of(cfg),
             "face_mean": run.face_mean.tolist(), "train_clips": [clips.names[i] for i in run.train_idx],
             "heldout_clips": [clips.names[i] for i in run.held_idx], "data": _plain(tc.data),
             # the split's groups: key names, and the group of every training / held-out clip
             "clip_groups": {"by": tc.holdout_by, "keys": keys,
                             "train": [index[run.groups[i]] for i in run.train_idx],
                             "heldout": [index[run.groups[i]] for i in run.held_idx]},
             "train": {k: _plain(v) for k, v in dataclasses.asdict(tc).items()},
             "total_steps": run.total, "world_size": run.world}
    if cfg.normalize_body:
        extra["body_mean"] = run.model.body_mean.tolist()
        extra["body_std"] = run.model.body_std.tolist()
    return extra


def _open_log(run: TrainRun, start: int):
    """``(file, csv writer)`` of ``out/log.csv`` on rank 0 (appended to when resuming, after dropping
    the rows of steps past the checkpoint, which the resumed run writes again), else ``(None, None)``."""
    if run.rank != 0:
        return None, None
    run.out.mkdir(parents=True, exist_ok=True)
    new = not (run.out / "log.csv").exists() or start == 0
    if not new:
        with open(run.out / "log.csv", newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if int(r["step"]) <= start]
        with open(run.out / "log.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, LOG_FIELDS)
            w.writeheader()
            w.writerows(rows)
    fh = open(run.out / "log.csv", "w" if new else "a", newline="")  # noqa: SIM115 - closed by train_loop
    writer = csv.DictWriter(fh, LOG_FIELDS)
    if new:
        writer.writeheader()
    return fh, writer


def _step(run: TrainRun, objective: nn.Module, step: int, writer, t0: float) -> LossTerms:
    """One step: the A update (B's style crossed in), then the B update (A's style); rows logged."""
    cfg, opt, sampler = run.cfg, run.opt, run.sampler
    progress = step / run.total
    for g in opt.param_groups:
        g["lr"] = cfg.lr * lr_factor(cfg, progress)
    a, b = (x.to(run.device) for x in sampler.pair(step))
    for update, (own, other) in enumerate(((a, b), (b, a))):
        terms = objective(own, other.style, progress)
        opt.zero_grad(set_to_none=True)
        terms.total.backward()
        opt.step()
        if writer is not None:
            values = terms.as_floats()
            row = {k: values[k] for k in LOG_FIELDS if k in values}
            row.update(step=step + 1, update="AB"[update], epoch=step // sampler.steps_per_epoch,
                       lr=opt.param_groups[0]["lr"],
                       seconds=round(run.seconds_before + time.perf_counter() - t0, 3))
            writer.writerow(row)
    return terms


def _time_is_up(run: TrainRun, t0: float) -> bool:
    """Whether the time limit is reached (rank 0 decides for every process)."""
    stop = run.tc.time_limit_s is not None and time.perf_counter() - t0 > run.tc.time_limit_s
    if run.world > 1:
        flag = torch.tensor([float(stop)])
        dist.broadcast(flag, 0)
        stop = bool(flag.item())
    return stop


def train_loop(run: TrainRun, objective: nn.Module, start: int) -> tuple[int, float]:
    """Steps ``start .. total`` (periodic checkpoints on rank 0); returns ``(steps done, t0)``."""
    tc, rank, total = run.tc, run.rank, run.total
    fh, writer = _open_log(run, start)
    run.model.train()
    done = start
    t0 = time.perf_counter()
    run.t_start = t0
    last_save = t0
    bar = tqdm(range(start, total), initial=start, total=total, desc="train", disable=rank != 0 or not tc.progress_bar)
    try:
        for step in bar:
            terms = _step(run, objective, step, writer, t0)
            done = step + 1
            if not math.isfinite(float(terms.total.detach())):
                raise FloatingPointError(f"loss became {float(terms.total.detach())} at step {step + 1}")
            if rank == 0:
                bar.set_postfix(loss=f"{float(terms.total.detach()):.3f}", recon=f"{float(terms.recon.detach()):.3f}")
                if (step + 1) % tc.ckpt_every == 0 and step + 1 < total:
                    run.save(run.out / f"step_{step + 1:06d}.pt", step + 1)
                    run.save(run.out / "last.pt", step + 1)
                    last_save = time.perf_counter()
                elif tc.ckpt_minutes and time.perf_counter() - last_save >= 60 * tc.ckpt_minutes and step + 1 < total:
                    run.save(run.out / "last.pt", step + 1)
                    last_save = time.perf_counter()
            if _time_is_up(run, t0):
                log.info("time limit reached after %d of %d steps", done, total)
                break
    finally:
        if fh is not None:
            fh.close()
    return done, t0


def save_final(run: TrainRun, done: int, t0: float) -> Path:
    """``last.pt`` (with the optimizer) and ``final.pt`` (weights only) on rank 0; returns ``final.pt``."""
    final = run.out / "final.pt"
    if run.rank == 0:
        run.save(run.out / "last.pt", done)
        run.save(final, done, with_optimizer=False)
    if run.world > 1:
        dist.barrier()
    return final


def train(tc: TrainConfig) -> Path:
    """Train and return the path of ``final.pt``: :func:`setup_run`, :func:`resume_run`,
    :func:`train_loop`, :func:`save_final`.

    Raises ``FileExistsError`` if ``out`` holds a run and ``resume`` is False.
    """
    run = setup_run(tc)
    start = resume_run(run)
    objective: nn.Module = Objective(run.model)
    if run.world > 1:
        objective = nn.parallel.DistributedDataParallel(objective)
    run.extra = _run_extra(run)
    done, t0 = train_loop(run, objective, start)
    return save_final(run, done, t0)
