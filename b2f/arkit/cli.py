"""``b2f train-arkit``: train a FLAME -> ARKit converter from ARKit animation."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import torch

from b2f.arkit.converter import ConverterConfig
from b2f.arkit.flame_map import FLAME_EXPR_DIM
from b2f.arkit.training import MOUTH_CHANNELS, TrainSettings, find_arkit_files, run
from contracts.face import EXPR_DIM


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="b2f train-arkit", description=__doc__.split("\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, help="synthetic world folder (uses DATA/arkit/**.npy)")
    src.add_argument("--arkit", type=Path, help="folder of ARKit (T, 51) .npy clips")
    p.add_argument("--matrix", type=Path, default=None, help="ARKit->FLAME matrix (mat_final.npy format); default: built-in map")
    p.add_argument("--out", type=Path, required=True, help="checkpoint to write")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--steps", type=int, default=None, help="optimizer steps (default 4000)")
    g.add_argument("--epochs", type=int, default=None, help="passes over the training frames instead of --steps")
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--lr", type=float, default=1e-3, help="AdamW learning rate (authors: 1e-4 for 1000 epochs)")
    p.add_argument("--mouth-weight-channel", choices=MOUTH_CHANNELS, default="jawOpen",
                   help="channel given the extra loss weight (code: jawOpen, paper: mouthClose)")
    p.add_argument("--mouth-weight", type=float, default=500.0)
    p.add_argument("--restart-epochs", type=int, default=None,
                   help="cosine warm restarts with this T_0 in epochs (authors: 50); default: one cosine decay")
    p.add_argument("--arch", choices=("moe", "mlp"), default="moe")
    p.add_argument("--expr-dims", type=int, choices=(EXPR_DIM, FLAME_EXPR_DIM), default=EXPR_DIM,
                   help="FLAME expression coefficients fed in (50 = B2F's output layout)")
    p.add_argument("--val-fraction", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-optimizer", action="store_true", help="omit the optimizer state (smaller file)")
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda if available)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.out.exists() and not args.force:
        raise FileExistsError(f"{args.out}: already exists (use --force to overwrite)")
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    steps = args.steps or 4000
    if args.epochs is not None:
        files = find_arkit_files(args.data, args.arkit)
        n_frames = sum(np.load(f, mmap_mode="r").shape[0] for f in files) * (1 - args.val_fraction)
        steps = max(1, args.epochs * max(1, math.floor(n_frames / args.batch_size)))
    settings = TrainSettings(
        steps=steps,
        batch_size=args.batch_size,
        lr=args.lr,
        mouth_channel=args.mouth_weight_channel,
        mouth_weight=args.mouth_weight,
        restart_period_epochs=args.restart_epochs,
        seed=args.seed,
    )
    summary = run(
        args.out,
        data=args.data,
        arkit_dir=args.arkit,
        matrix_path=args.matrix,
        cfg=ConverterConfig(arch=args.arch),
        settings=settings,
        expr_dims=args.expr_dims,
        val_fraction=args.val_fraction,
        save_optimizer=not args.no_optimizer,
        device=device,
    )
    val = summary["val"]
    msg = f"wrote {summary['out']} ({summary['frames']} training frames, {summary['seconds']:.1f} s)"
    if val:
        msg += f"; validation RMSE {val['rmse']:.4f}, MAE {val['mae']:.4f}, jawOpen MAE {val['mae_jawOpen']:.4f}"
    print(msg)
    return 0
