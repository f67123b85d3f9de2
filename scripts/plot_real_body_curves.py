"""Learning curves of one run on several evaluation sets, each beside its anchors (docs/model.md).

    python scripts/plot_real_body_curves.py --out docs/img/model/real_body_curves.png \
        --panel "held-out real, set 1=RUN/curve_real1.csv:RUN/eval/real1.csv" --panel ... \
        --log RUN/log.csv

A panel's first CSV is ``b2f evaluate --no-anchor --csv`` over the run's step checkpoints (one row
each, ``step_NNNNNN`` in the checkpoint name); its second is the evaluation of the latest
checkpoint with the anchors (ridge, oracle) on the same clips, from the same run. Drawn: the
aligned ℓ2 and the motion error (``l2_motion``) per step, the ridge's ℓ2, the still face's motion
error and the oracle's ℓ2 as horizontal lines. ``--log`` adds the training reconstruction term.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def curve(path: str) -> pd.DataFrame:
    """The rows of step checkpoints of an evaluation CSV, with their step, sorted."""
    df = pd.read_csv(path)
    steps = df.checkpoint.astype(str).str.extract(r"step_(\d+)", expand=False)
    df = df[steps.notna()].assign(step=steps.dropna().astype(int))
    if df.empty:
        raise ValueError(f"{path}: no rows of step checkpoints (step_NNNNNN in the checkpoint column)")
    return df.sort_values("step")


def anchors(path: str) -> dict[str, float]:
    """Ridge ℓ2, oracle ℓ2 and the still face's motion error of an evaluation CSV with anchors."""
    df = pd.read_csv(path)
    out = {"still motion": float(df.l2_motion_still.dropna().iloc[0])}
    for variant, key in (("ridge", "ridge ℓ2"), ("oracle", "oracle ℓ2")):
        rows = df[df.variant == variant]
        if len(rows):
            out[key] = float(rows.l2_aligned.iloc[0])
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--panel", action="append", required=True, metavar="TITLE=CURVE_CSV:ANCHOR_CSV")
    p.add_argument("--log", type=Path, help="the run's log.csv (training reconstruction term)")
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args(argv)
    panels = []
    for item in a.panel:
        title, sep, rest = item.partition("=")
        cpath, sep2, apath = rest.partition(":")
        if not sep or not sep2:
            raise SystemExit(f"--panel {item!r}: expected TITLE=CURVE_CSV:ANCHOR_CSV")
        panels.append((title, curve(cpath), anchors(apath)))
    n = len(panels) + bool(a.log)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.4), squeeze=False)
    styles = {"ridge ℓ2": ("k", "--"), "still motion": ("grey", "-."), "oracle ℓ2": ("g", ":")}
    for ax, (title, df, anc) in zip(axes[0], panels, strict=False):
        ax.plot(df.step, df.l2_aligned, "-o", ms=3, color="C0", label="ℓ2 aligned")
        ax.plot(df.step, df.l2_motion, "-s", ms=3, color="C1", label="motion error (l2_motion)")
        for key, value in anc.items():
            color, ls = styles[key]
            ax.axhline(value, color=color, ls=ls, lw=1, label=key)
        ax.set(title=title, xlabel="optimiser steps", ylabel="ℓ2")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if a.log:
        log = pd.read_csv(a.log)
        log = log[log["update"] == "A"]  # (log.update is the DataFrame method)
        roll = log.recon.rolling(50, min_periods=1).mean()
        ax = axes[0][-1]
        ax.plot(log.step, roll, color="C2")
        ax.set(title="training reconstruction (standard units, mean of 50)", xlabel="optimiser steps")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
