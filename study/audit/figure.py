"""The audit figure: body-face coupling of every side against the random-pairing null, and the
face motion of every side in the data and on screen."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

#: colour per condition shown on a side
COLOURS: dict[str, str] = {"aligned": "#1f77b4", "misaligned": "#d62728", "static": "#7f7f7f",
                           "step": "#9467bd", "instructed": "#8c564b"}


def _strip(ax, table: pd.DataFrame, column: str, label: str) -> None:
    groups = [("method", table["method"]), ("baseline", table["baseline"])]
    exps = list(dict.fromkeys(table["experiment"].replace("", "catch")))
    for side, conds in groups:
        for i, exp in enumerate(exps):
            sel = table["experiment"].replace("", "catch") == exp
            for cond in sorted(set(conds[sel])):
                rows = table[sel & (conds == cond)]
                x = i + (-0.15 if side == "method" else 0.15) + np.linspace(-0.05, 0.05, len(rows))
                ax.scatter(x, rows[f"{column}_{side}"], s=22, color=COLOURS.get(cond, "k"),
                           label=cond, zorder=3)
    ax.set_xticks(range(len(exps)), exps)
    ax.set_ylabel(label)
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), fontsize=7, loc="best")


def audit_figure(table: pd.DataFrame) -> Figure:
    """Three panels: coupling (with the null's histogram), face std, on-screen inset energy."""
    fig = Figure(figsize=(11, 3.4), layout="constrained")
    ax_null, ax_c, ax_s, ax_e = fig.subplots(1, 4, width_ratios=[1, 2, 2, 2])
    null = np.asarray(table.attrs.get("null", []), dtype=float)
    if null.size:
        ax_null.hist(null, bins=15, orientation="horizontal", color="#bbbbbb")
        ax_null.axhline(np.percentile(null, 95), color="k", lw=0.8, ls="--")
    ax_null.set_title("random pairings", fontsize=9)
    ax_null.set_ylabel("body-face coupling")
    _strip(ax_c, table, "coupling", "body-face coupling")
    ax_c.sharey(ax_null)
    ax_c.set_title("coupling by side (dashed: null 95 %)", fontsize=9)
    if null.size:
        ax_c.axhline(np.percentile(null, 95), color="k", lw=0.8, ls="--")
    _strip(ax_s, table, "face_std", "face motion (ARKit std)")
    ax_s.set_title("face motion in the data", fontsize=9)
    _strip(ax_e, table, "screen_energy", "inset motion energy (grey levels/frame)")
    ax_e.set_title("face inset on screen", fontsize=9)
    return fig
