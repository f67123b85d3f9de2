"""Benchmark: MoE converter vs a plain MLP of similar size on the synthetic round trip.

ARKit ground truth of a synthetic world -> FLAME (the ARKit->FLAME matrix) -> converter -> ARKit,
on held-out clips. Both networks get the same pairs, steps, batch, optimiser and loss (MSE +
500 x the mouth channel). Also printed, as a floor: the linear least-squares inverse of the map
fitted on the training pairs (the synthetic map is linear, so a linear inverse exists).

Prints errors (ARKit weight units), training time, inference time (medians), parameter counts.
Usage::

    python bench/bench_converter.py [--clips 120] [--steps 3000] [--seeds 0 1] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def _time_inference(model: torch.nn.Module, x: torch.Tensor, repeats: int = 7) -> float:
    model.eval()
    times = []
    with torch.no_grad():
        model(x)  # warm-up
        for _ in range(repeats):
            t0 = time.perf_counter()
            model(x)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    from b2f.arkit.converter import ConverterConfig, count_parameters
    from b2f.arkit.flame_map import load_arkit_to_flame
    from b2f.arkit.training import (
        PairSet,
        TrainSettings,
        evaluate,
        find_arkit_files,
        load_arkit_clip,
        make_pairs,
        split_files,
        train_converter,
    )

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=None, help="existing synthetic world (default: generate one)")
    p.add_argument("--clips", type=int, default=120)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--mouth-weight-channel", default="jawOpen")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)

    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            from b2f.synth import generate_world

            data = Path(tmp) / "world"
            generate_world(data, args.clips, seed=1234, progress=False)
        files = find_arkit_files(data)
        matrix = load_arkit_to_flame(None)
        train_files, val_files = split_files(files, 0.15, seed=0)
        train = make_pairs([load_arkit_clip(f) for f in train_files], matrix)
        val = make_pairs([load_arkit_clip(f) for f in val_files], matrix)
    print(f"pairs: {len(train)} train frames ({len(train_files)} clips), {len(val)} held-out frames ({len(val_files)} clips)")
    print(f"CPU threads: {args.threads}  (timings on a shared machine are inflated by other load)")

    # linear floor: least-squares inverse of the map on the training pairs
    x1 = np.concatenate([train.flame, np.ones((len(train), 1), np.float32)], axis=1)
    w, *_ = np.linalg.lstsq(x1, train.arkit, rcond=None)
    lin_pred = np.concatenate([val.flame, np.ones((len(val), 1), np.float32)], axis=1) @ w
    lin_err = lin_pred - val.arkit
    results: dict[str, object] = {
        "linear_lstsq": {"rmse": float(np.sqrt(np.mean(lin_err**2))), "mae": float(np.mean(np.abs(lin_err)))},
        "zero_predictor": {"rmse": float(np.sqrt(np.mean(val.arkit**2))), "mae": float(np.mean(np.abs(val.arkit)))},
        "runs": [],
    }
    clip_x = torch.as_tensor(val.flame[:300])
    batch_x = torch.as_tensor(np.resize(val.flame, (10000, val.flame.shape[1])))
    for seed in args.seeds:
        for arch in ("moe", "mlp"):
            cfg = ConverterConfig(arch=arch)
            settings = TrainSettings(
                steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                mouth_channel=args.mouth_weight_channel, seed=seed,
            )  # fmt: skip
            res = train_converter(train, cfg, settings, val=val, progress=False)
            train_err = evaluate(res.model, PairSet(train.flame[:20000], train.arkit[:20000]))
            run = {
                "arch": arch,
                "seed": seed,
                "params": count_parameters(res.model),
                "val": res.val,
                "train_rmse": train_err["rmse"],
                "train_seconds": res.seconds,
                "ms_per_300_frame_clip": 1e3 * _time_inference(res.model, clip_x),
                "ms_per_10k_frames": 1e3 * _time_inference(res.model, batch_x),
            }
            results["runs"].append(run)  # type: ignore[union-attr]
            v = res.val
            print(
                f"seed {seed} {arch:>3}: {run['params']:,} params | held-out RMSE {v['rmse']:.4f} MAE {v['mae']:.4f} "
                f"max {v['max_abs']:.3f} jawOpen MAE {v['mae_jawOpen']:.4f} mouthClose MAE {v['mae_mouthClose']:.4f} "
                f"| train RMSE {run['train_rmse']:.4f} | train {res.seconds:.0f} s | "
                f"infer {run['ms_per_300_frame_clip']:.2f} ms / 300 frames, {run['ms_per_10k_frames']:.1f} ms / 10k"
            )
    runs = results["runs"]  # type: ignore[assignment]
    for arch in ("moe", "mlp"):
        rm = [r["val"]["rmse"] for r in runs if r["arch"] == arch]
        print(f"{arch}: median held-out RMSE over {len(rm)} seed(s) {statistics.median(rm):.4f}")
    moe = statistics.median([r["val"]["rmse"] for r in runs if r["arch"] == "moe"])
    mlp = statistics.median([r["val"]["rmse"] for r in runs if r["arch"] == "mlp"])
    print(f"ratio MoE/MLP held-out RMSE: {moe / mlp:.3f}")
    print(f"reference: linear least-squares RMSE {results['linear_lstsq']['rmse']:.4f}; all-zero predictor RMSE {results['zero_predictor']['rmse']:.4f}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
