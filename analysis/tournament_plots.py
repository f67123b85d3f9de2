"""Figures of the multi-system designs: ranked Bradley–Terry scores, win-rate matrices,
appropriateness. Each function draws one experiment on a new Figure (one panel per question)
and returns the Figure (matplotlib only, no pyplot)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from analysis.plots import OKABE_ITO


def _panels(n: int, width: float, height: float) -> tuple[Figure, list]:
    fig = Figure(figsize=(max(5.5, width * n), height), layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    return fig, list(axes)


def bt_figure(bt: pd.DataFrame, experiment: str, ci: float = 0.95) -> Figure:
    """Scores (logits, mean 0) with their participant-bootstrap intervals, best at the top."""
    rows = bt[bt["experiment"] == experiment]
    questions = list(dict.fromkeys(rows["question"]))
    k = rows["system"].nunique()
    fig, axes = _panels(len(questions), 4.2, 0.9 + 0.45 * k)
    for ax, question in zip(axes, questions, strict=True):
        g = rows[rows["question"] == question].sort_values("score")
        y = np.arange(len(g))
        # a percentile interval of a small bootstrap need not hold the point estimate: no negative arm
        lo = np.clip(g["score"] - g["ci_low"], 0.0, None).fillna(0.0)
        hi = np.clip(g["ci_high"] - g["score"], 0.0, None).fillna(0.0)
        ax.errorbar(g["score"], y, xerr=[lo, hi], fmt="o", color=OKABE_ITO[0], ecolor="#555", capsize=3)
        ax.axvline(0, color="#bbb", lw=0.8, zorder=0)
        ax.set_yticks(y, g["system"])
        ax.set_title(f"{question} (N = {int(g['n_participants'].max())})", fontsize=10)
        ax.set_xlabel("Bradley–Terry score (logit, mean 0)")
    fig.suptitle(f"{experiment}: scores with {round(100 * ci)}% participant-bootstrap intervals",
                 fontsize=10)
    return fig


def win_matrix_figure(wins: pd.DataFrame, bt: pd.DataFrame, experiment: str) -> Figure:
    """Row system's win rate against the column system (ties count half), rows by score."""
    rows = wins[wins["experiment"] == experiment]
    questions = list(dict.fromkeys(rows["question"]))
    k = len(set(rows["system"]))
    fig, axes = _panels(len(questions), 1.0 + 0.75 * k, 0.9 + 0.7 * k)
    for ax, question in zip(axes, questions, strict=True):
        order = (bt[(bt["experiment"] == experiment) & (bt["question"] == question)]
                 .sort_values("score", ascending=False)["system"].tolist())
        g = rows[rows["question"] == question]
        m = g.pivot(index="system", columns="opponent", values="win_rate").reindex(index=order, columns=order)
        n = g.pivot(index="system", columns="opponent", values="n").reindex(index=order, columns=order)
        im = ax.imshow(m.to_numpy(float), cmap="PuOr_r", vmin=0, vmax=1)
        for i in range(len(order)):
            for j in range(len(order)):
                v = m.iat[i, j]
                if pd.notna(v):
                    ax.text(j, i, f"{100 * v:.0f}%\n(n={int(n.iat[i, j])})", ha="center",
                            va="center", fontsize=7, color="white" if abs(v - 0.5) > 0.3 else "black")
        ax.set_xticks(range(len(order)), order, rotation=30, ha="right")
        ax.set_yticks(range(len(order)), order)
        ax.set_xlabel("opponent")
        ax.set_title(question, fontsize=10)
    fig.colorbar(im, ax=axes, shrink=0.8, label="win rate of the row system")
    fig.suptitle(f"{experiment}: pairwise win rates", fontsize=10)
    return fig


def appropriateness_figure(table: pd.DataFrame, experiment: str, ci: float = 0.95) -> Figure:
    """Matched share per system with its participant-bootstrap interval; 50% = chance."""
    rows = table[table["experiment"] == experiment]
    questions = list(dict.fromkeys(rows["question"]))
    k = rows["system"].nunique()
    fig, axes = _panels(len(questions), 5.0, 0.9 + 0.45 * k)
    for ax, question in zip(axes, questions, strict=True):
        g = rows[rows["question"] == question].sort_values("matched_share")
        y = np.arange(len(g))
        share = 100 * g["matched_share"]
        ax.errorbar(share, y, xerr=[share - 100 * g["ci_low"], 100 * g["ci_high"] - share],
                    fmt="o", color=OKABE_ITO[2], ecolor="#555", capsize=3)
        ax.axvline(50, color="#999", ls="--", lw=0.9, zorder=0)
        ax.set_yticks(y, [f"{s} (n={n})" for s, n in zip(g["system"], g["n"], strict=True)])
        ax.set_xlim(0, 100)
        ax.set_xlabel("% of votes for the matched face (50% = chance)")
        ax.set_title(question, fontsize=10)
    fig.suptitle(f"{experiment}: matched share, {round(100 * ci)}% participant-bootstrap intervals",
                 fontsize=10)
    return fig
