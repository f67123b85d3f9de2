"""``b2f train``: train a B2F model on a directory of Motion-X clips."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import torch

from b2f.model.config import ABLATIONS, PRESETS, VARIANTS
from b2f.training.split import HOLDOUT_BY
from b2f.training.train import TrainConfig, train


def parse_overrides(items: list[str]) -> dict:
    """``["lr=2e-3", "normalize_face=false"]`` -> ``{"lr": 0.002, "normalize_face": False}``
    (values are read as JSON where they parse, else kept as strings); ``ValueError`` names a
    malformed item."""
    out: dict = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {item!r}: expected FIELD=VALUE")
        low = raw.strip().lower()
        try:
            value = json.loads(low if low in ("true", "false", "null") else raw)
        except json.JSONDecodeError:
            value = raw
        out[key.strip()] = value
    return out


def _weights(text: str) -> tuple[float, ...]:
    """``"2,1,1"`` -> ``(2.0, 1.0, 1.0)``: positive finite numbers."""
    try:
        out = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers") from None
    if not out or any(not (w > 0 and w < float("inf")) for w in out):
        raise argparse.ArgumentTypeError(f"{text!r}: weights must be positive")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="b2f train", description="Train a B2F model (DDP under torchrun).")
    p.add_argument("--data", type=Path, required=True, action="append",
                   help="dataset folder (b2f synth output or Motion-X tree); repeat to train on several")
    p.add_argument("--out", type=Path, required=True, help="run folder (log.csv, checkpoints)")
    p.add_argument("--preset", choices=PRESETS, default="tiny")
    p.add_argument("--variant", choices=VARIANTS, default="fixed")
    p.add_argument("--ablation", choices=tuple(ABLATIONS), default="none")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--steps", type=int, help="optimiser steps (each = an A and a B update)")
    g.add_argument("--epochs", type=float, help="passes over the training segments")
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/last.pt")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--holdout", type=float, default=0.1, help="fraction of clips held out (stored in the checkpoint)")
    p.add_argument("--batch-size", type=int, help="per-process batch size (default: the preset's)")
    p.add_argument("--holdout-by", choices=HOLDOUT_BY, default="source",
                   help="what --holdout holds out whole: a captured take with all its augmented copies "
                   "(source, default), a content x style cell, an actor, or single clips")
    p.add_argument("--ckpt-every", type=int, default=500)
    p.add_argument("--ckpt-minutes", type=float,
                   help="also write RUN_DIR/last.pt whenever this many minutes passed since the last checkpoint")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--threads", type=int, help="torch CPU threads")
    p.add_argument("--time-limit", type=float, help="stop after this many seconds")
    p.add_argument("--init-from", type=Path, help="fine-tune: start from this checkpoint's weights")
    p.add_argument("--refit-body-stats", action="store_true",
                   help="with --init-from: recompute the body statistics from this run's data")
    p.add_argument("--balance-sources", action="store_true",
                   help="several --data folders: equal shares of segments and body statistics")
    p.add_argument("--source-weights", type=_weights, metavar="W1,W2,...",
                   help="with --balance-sources: the folders' shares of the segments in this proportion, "
                   "one weight per --data in order (e.g. 2,1,1: half from the first)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a model/recipe field of B2FConfig, e.g. --set lr=2e-3 (repeatable)")
    a = p.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    overrides = parse_overrides(a.set)
    if a.batch_size:
        overrides["batch_size"] = a.batch_size
    data = a.data[0] if len(a.data) == 1 else a.data
    if a.source_weights is not None and (not a.balance_sources or len(a.source_weights) != len(a.data)):
        p.error(f"--source-weights needs --balance-sources and one weight per --data ({len(a.data)})")
    final = train(TrainConfig(data, a.out, a.preset, a.variant, a.ablation, a.steps, a.epochs, a.resume,
                              a.seed, a.holdout, a.ckpt_every, a.device, overrides,
                              time_limit_s=a.time_limit, init_from=a.init_from,
                              refit_body_stats=a.refit_body_stats, balance_sources=a.balance_sources,
                              holdout_by=a.holdout_by, ckpt_minutes=a.ckpt_minutes,
                              source_weights=a.source_weights))
    logging.getLogger(__name__).info("final checkpoint %s", final)
    print(final)
    return 0


if __name__ == "__main__":  # torchrun -m b2f.training.cli ...
    raise SystemExit(main())
