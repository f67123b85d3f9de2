"""Training of the FLAME -> ARKit converter from ARKit animation (``b2f train-arkit``: :mod:`b2f.arkit.cli`).

Training pairs are made as the authors made theirs (supplement §7): ARKit animation (here, by
default, the synthetic world's ARKit ground truth; the authors used BEAT) is mapped to FLAME by a
linear ARKit -> FLAME matrix (a user's ``mat_final.npy``-format file, or the synthetic world's
built-in map), and the converter learns the way back. Loss: MSE over the 51 outputs plus
``mouth_weight`` (500) times the MSE of one mouth channel — ``jawOpen`` as in the authors' code,
``mouthClose`` as in the paper (``OFFICIAL_B2F.md`` §9, §11 row 27). AdamW with cosine warm
restarts per epoch, as in their script.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from b2f.arkit.converter import CHECKPOINT_KIND, N_FLAME, ConverterConfig, build_converter
from b2f.arkit.flame_map import FLAME_EXPR_DIM, arkit_to_flame, load_arkit_to_flame
from b2f.arkit.names import ARKIT_INDEX, N_ARKIT
from b2f.model.checkpoint import save_checkpoint
from b2f.training.dataset import split_clips
from contracts.face import EXPR_DIM

log = logging.getLogger(__name__)

MOUTH_CHANNELS = ("jawOpen", "mouthClose")


@dataclass
class TrainSettings:
    """Optimisation settings (defaults: the authors' script, except lr, see ``docs/converter.md``)."""

    steps: int = 4000
    batch_size: int = 512
    lr: float = 1e-3
    weight_decay: float = 5e-5
    # None: one cosine decay over the whole run (ends near lr 0; suits short runs). An int T_0:
    # the authors' CosineAnnealingWarmRestarts(T_0=50, T_mult=2) in (fractional) epochs.
    restart_period_epochs: int | None = None
    restart_mult: int = 2
    mouth_channel: str = "jawOpen"
    mouth_weight: float = 500.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mouth_channel not in MOUTH_CHANNELS:
            raise ValueError(f"mouth channel {self.mouth_channel!r}: expected one of {MOUTH_CHANNELS}")
        if self.steps < 1 or self.batch_size < 2:
            raise ValueError(f"need steps >= 1 and batch size >= 2, got {self.steps}, {self.batch_size}")


@dataclass
class PairSet:
    """Training pairs: FLAME inputs ``(N, 103)`` and ARKit targets ``(N, 51)``, float32."""

    flame: np.ndarray
    arkit: np.ndarray

    def __len__(self) -> int:
        return int(self.flame.shape[0])


@dataclass
class TrainResult:
    model: nn.Module
    history: list[dict[str, float]] = field(default_factory=list)
    val: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0
    optimizer_state: dict[str, Any] | None = None


# --------------------------------------------------------------------------------------------
# Data


def find_arkit_files(data: str | Path | None = None, arkit_dir: str | Path | None = None) -> list[Path]:
    """ARKit clips ``(T, 51)`` ``.npy``: ``DATA/arkit/**`` of a synthetic world, or any folder."""
    if (data is None) == (arkit_dir is None):
        raise ValueError("give exactly one of a synthetic world folder (--data) or an ARKit folder (--arkit)")
    root = Path(data) / "arkit" if data is not None else Path(arkit_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: ARKit folder not found")
    files = sorted(root.rglob("*.npy"))
    if not files:
        raise ValueError(f"{root}: no ARKit .npy clips found")
    return files


def load_arkit_clip(path: Path) -> np.ndarray:
    """One ARKit clip ``(T, 51)`` float32; raises ``ValueError`` naming the file."""
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - numpy raises many types for a bad file
        raise ValueError(f"{path}: unreadable ARKit clip ({exc.__class__.__name__})") from None
    if arr.ndim != 2 or arr.shape[1] != N_ARKIT:
        raise ValueError(f"{path}: ARKit clip must be (T, {N_ARKIT}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{path}: ARKit clip has NaN or inf")
    return arr.astype(np.float32)


def make_pairs(arkit_clips: Sequence[np.ndarray], matrix: np.ndarray | None = None, expr_dims: int = EXPR_DIM) -> PairSet:
    """Map ARKit clips to FLAME with the ARKit -> FLAME matrix and pair them with their source.

    Parameters
    ----------
    arkit_clips : clips ``(T_i, 51)``.
    matrix : an ARKit -> FLAME map as returned by ``b2f.arkit.flame_map.load_arkit_to_flame``
        (``None``: the built-in default).
    expr_dims : FLAME expression coefficients kept in the input (50 = B2F's layout at inference:
        coefficients 50..99 zeroed; 100 = all of them, as the authors trained on BEAT).
    """
    if expr_dims not in (EXPR_DIM, FLAME_EXPR_DIM):
        raise ValueError(f"expr_dims must be {EXPR_DIM} or {FLAME_EXPR_DIM}, got {expr_dims}")
    arkit = np.concatenate([np.asarray(c, dtype=np.float32) for c in arkit_clips], axis=0)  # (N, 51)
    flame = np.asarray(arkit_to_flame(arkit, matrix), dtype=np.float32)  # (N, 103)
    if flame.shape != (arkit.shape[0], N_FLAME):
        raise ValueError(f"ARKit->FLAME map gave shape {flame.shape}, expected ({arkit.shape[0]}, {N_FLAME})")
    if expr_dims == EXPR_DIM:
        flame = flame.copy()
        flame[:, EXPR_DIM:FLAME_EXPR_DIM] = 0.0
    return PairSet(flame=flame, arkit=arkit)


def split_files(files: Sequence[Path], val_fraction: float = 0.1, seed: int = 0) -> tuple[list[Path], list[Path]]:
    """Split clip files (not frames) into train and validation, at least one clip each if possible
    (:func:`b2f.training.dataset.split_clips` with ``at_least_one``)."""
    files = list(files)
    train_idx, val_idx = split_clips(len(files), val_fraction, seed, at_least_one=True)
    return [files[i] for i in train_idx], [files[i] for i in val_idx]


# --------------------------------------------------------------------------------------------
# Loss, evaluation, training


def converter_loss(pred: torch.Tensor, target: torch.Tensor, mouth_index: int, mouth_weight: float) -> torch.Tensor:
    """MSE over all channels + ``mouth_weight`` x MSE of channel ``mouth_index``. (N, 51) each."""
    mse = torch.mean((pred - target) ** 2)
    mouth = torch.mean((pred[:, mouth_index] - target[:, mouth_index]) ** 2)
    return mse + mouth_weight * mouth


@torch.no_grad()
def evaluate(model: nn.Module, pairs: PairSet, device: torch.device | str = "cpu", batch: int = 8192) -> dict[str, float]:
    """Round-trip errors of ``model`` on ``pairs`` (eval mode): RMSE, MAE, max abs error, and the
    MAE of jawOpen and mouthClose, all in ARKit weight units."""
    model.eval()
    preds = []
    for i in range(0, len(pairs), batch):
        x = torch.as_tensor(pairs.flame[i : i + batch], device=device)
        preds.append(model(x).cpu())
    pred = torch.cat(preds).numpy()
    err = pred - pairs.arkit
    return {
        "rmse": float(np.sqrt(np.mean(err**2))),
        "mae": float(np.mean(np.abs(err))),
        "max_abs": float(np.max(np.abs(err))),
        "mae_jawOpen": float(np.mean(np.abs(err[:, ARKIT_INDEX["jawOpen"]]))),
        "mae_mouthClose": float(np.mean(np.abs(err[:, ARKIT_INDEX["mouthClose"]]))),
    }


def _optimizer(model: nn.Module, settings: TrainSettings) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler]:
    """AdamW with one cosine decay over the steps, or cosine warm restarts per epoch."""
    opt = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    if settings.restart_period_epochs is None:
        return opt, torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=settings.steps)
    return opt, torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(
        opt, T_0=settings.restart_period_epochs, T_mult=settings.restart_mult
    )


def train_converter(
    train: PairSet,
    cfg: ConverterConfig,
    settings: TrainSettings,
    device: torch.device | str = "cpu",
    val: PairSet | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train a converter of architecture ``cfg.arch`` on ``train`` pairs; returns the model in
    eval mode with its loss history and (if given) validation errors."""
    if len(train) < 2:
        raise ValueError(f"need at least 2 training frames, got {len(train)}")
    torch.manual_seed(settings.seed)
    gen = torch.Generator().manual_seed(settings.seed)
    model = build_converter(cfg).to(device)
    opt, sched = _optimizer(model, settings)
    x_all = torch.as_tensor(train.flame, device=device)
    y_all = torch.as_tensor(train.arkit, device=device)
    n = x_all.shape[0]
    bs = min(settings.batch_size, n)
    batches_per_epoch = max(1, n // bs)  # drop the last partial batch (BatchNorm needs > 1 row)
    mouth = ARKIT_INDEX[settings.mouth_channel]
    history: list[dict[str, float]] = []
    t0 = time.perf_counter()
    step = 0
    epoch = 0
    running = 0.0
    bar = tqdm(total=settings.steps, desc=f"train-arkit ({cfg.arch})", disable=not progress, leave=False)
    model.train()
    while step < settings.steps:
        perm = torch.randperm(n, generator=gen).to(device)
        for b in range(batches_per_epoch):
            if step >= settings.steps:
                break
            idx = perm[b * bs : (b + 1) * bs]
            loss = converter_loss(model(x_all[idx]), y_all[idx], mouth, settings.mouth_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if settings.restart_period_epochs is None:
                sched.step()
            else:
                sched.step(epoch + (b + 1) / batches_per_epoch)
            running += loss.item()
            step += 1
            bar.update(1)
            if step % 100 == 0 or step == settings.steps:
                k = step % 100 or 100
                history.append({"step": step, "loss": running / k, "lr": opt.param_groups[0]["lr"]})
                bar.set_postfix(loss=f"{running / k:.4g}")
                running = 0.0
        epoch += 1
    bar.close()
    seconds = time.perf_counter() - t0
    model.eval()
    result = TrainResult(model=model, history=history, seconds=seconds, optimizer_state=opt.state_dict())
    if val is not None and len(val):
        result.val = evaluate(model, val, device)
    return result


def run(
    out: Path,
    data: Path | None = None,
    arkit_dir: Path | None = None,
    matrix_path: Path | None = None,
    cfg: ConverterConfig | None = None,
    settings: TrainSettings | None = None,
    expr_dims: int = EXPR_DIM,
    val_fraction: float = 0.1,
    save_optimizer: bool = True,
    device: str = "cpu",
    progress: bool = True,
) -> dict[str, Any]:
    """Make pairs, train, write the checkpoint; returns a summary (validation errors etc.)."""
    cfg = cfg or ConverterConfig()
    settings = settings or TrainSettings()
    files = find_arkit_files(data, arkit_dir)
    matrix = load_arkit_to_flame(matrix_path)
    train_files, val_files = split_files(files, val_fraction, settings.seed)
    train = make_pairs([load_arkit_clip(p) for p in train_files], matrix, expr_dims)
    val = make_pairs([load_arkit_clip(p) for p in val_files], matrix, expr_dims) if val_files else None
    log.info("train-arkit: %d clips (%d frames) train, %d clips validation", len(train_files), len(train), len(val_files))
    result = train_converter(train, cfg, settings, device, val, progress)
    extra = {
        "settings": asdict(settings),
        "expr_dims": expr_dims,
        "matrix": str(matrix_path) if matrix_path else "builtin",
        "data": str(data or arkit_dir),
        "n_train_frames": len(train),
        "n_val_frames": len(val) if val else 0,
        "val": result.val,
        "history": result.history,
        "train_seconds": result.seconds,
    }
    save_checkpoint(
        out,
        kind=CHECKPOINT_KIND,
        model=result.model.state_dict(),
        model_config=asdict(cfg),
        optimizer=result.optimizer_state if save_optimizer else None,
        step=settings.steps,
        extra=extra,
    )
    return {"out": str(out), "val": result.val, "seconds": result.seconds, "frames": len(train)}

