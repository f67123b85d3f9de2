"""Plot learning curves from `b2f evaluate --csv` files of a run's checkpoints (docs/model.md).

    python scripts/plot_learning_curves.py --out docs/img/model/learning_curves.png \
        --run "tiny fixed (shipped recipe)=runs/ship/step_*.eval.csv" --run "..."

Each ``--run LABEL=GLOB`` names the evaluation CSVs of one run's checkpoints (``step_NNNNNN`` in
the file name gives the step; ``final`` the last). The ridge anchor's row of the first CSV is
drawn as a dashed line.
"""

from __future__ import annotations

import argparse
import glob
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def load_run(pattern: str) -> pd.DataFrame:
    """One row per checkpoint: step plus the model's and the anchor's evaluation columns."""
    rows = []
    for path in sorted(glob.glob(pattern)):
        m = re.search(r"step_(\d+)", path)
        if not m:
            continue
        ev = pd.read_csv(path)
        model = ev[ev.variant != "ridge"].iloc[0].to_dict()
        ridge = ev[ev.variant == "ridge"]
        model["ridge_l2"] = float(ridge.l2_aligned.iloc[0]) if len(ridge) else float("nan")
        model["step"] = int(m.group(1))
        rows.append(model)
    if not rows:
        raise ValueError(f"{pattern}: no evaluation CSVs of step checkpoints")
    return pd.DataFrame(rows).sort_values("step")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", action="append", required=True, metavar="LABEL=GLOB")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--logx", action="store_true", help="log-scale steps (runs of very different lengths)")
    a = p.parse_args(argv)
    runs = []
    for item in a.run:
        label, _, pattern = item.partition("=")
        runs.append((label, load_run(pattern)))
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2))
    for i, (label, df) in enumerate(runs):
        c = f"C{i}"
        axes[0].plot(df.step, df.l2_aligned, "-o", color=c, ms=3, label=label)
        axes[0].plot(df.step, df.l2_deranged, ":", color=c,
                     label="dotted: the same run, deranged body" if i == 0 else None)
        axes[1].plot(df.step, df.amplitude, "-o", color=c, ms=3, label=label)
        axes[2].plot(df.step, df.style_shift, "-o", color=c, ms=3, label=label)
    first = runs[0][1]
    axes[0].axhline(first.ridge_l2.iloc[0], color="k", ls="--", lw=1, label="ridge anchor (aligned)")
    axes[0].axhline(first.l2_static.iloc[0], color="grey", ls="-.", lw=1, label="static mean face")
    axes[0].set(title="held-out expression ℓ2 (lower is better)", xlabel="optimiser steps", ylabel="ℓ2")
    axes[1].axhspan(0.8, 1.25, color="g", alpha=0.1)
    axes[1].set(title="motion amplitude (generated std / truth's)", xlabel="optimiser steps")
    axes[2].set(title="style shift (1 = full persona change)", xlabel="optimiser steps")
    for ax in axes:
        if a.logx:
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    axes[1].set_ylim(bottom=0)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
