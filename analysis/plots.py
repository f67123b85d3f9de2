"""Figures (matplotlib only). Every function takes ``ax=None`` and returns the ``Axes``.

Without an ``ax`` a new :class:`matplotlib.figure.Figure` is made directly (no pyplot), so
nothing here touches pyplot's global state or the backend; pass an ``ax`` from
``plt.subplots()`` in a notebook to display inline.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from contracts.responses import CATEGORIES

#: colour-blind-safe diverging palette (ColorBrewer PuOr-5): purple = method, orange = baseline
PALETTE: dict[str, str] = {
    "strongly_method": "#5e3c99", "slightly_method": "#b2abd2", "no_difference": "#d9d9d9",
    "slightly_baseline": "#fdb863", "strongly_baseline": "#e66101",
}
#: Okabe-Ito colours (colour-blind safe) for categorical series
OKABE_ITO: tuple[str, ...] = ("#0072b2", "#e69f00", "#009e73", "#cc79a7", "#56b4e9", "#d55e00")
#: segments narrower than this (percent) get no label
MIN_LABEL = 5.0


def _new_ax(figsize: tuple[float, float]) -> Axes:
    return Figure(figsize=figsize, layout="constrained").add_subplot()


def _labels(method: str, baseline: str) -> dict[str, str]:
    return {"strongly_method": f"Strongly {method}", "slightly_method": f"Slightly {method}",
            "no_difference": "No difference", "slightly_baseline": f"Slightly {baseline}",
            "strongly_baseline": f"Strongly {baseline}"}


def _text_colour(hex_colour: str) -> str:
    r, g, b = (int(hex_colour[i:i + 2], 16) / 255 for i in (1, 3, 5))
    return "white" if 0.299 * r + 0.587 * g + 0.114 * b < 0.5 else "black"


def plot_preferences(prefs: pd.DataFrame, experiment: str, *, ax: Axes | None = None,
                     questions: Sequence[str] | None = None, method_label: str = "method",
                     baseline_label: str | None = None, legend: bool = True) -> Axes:
    """Diverging stacked bars centred on "no difference", one row per question.

    Parameters
    ----------
    prefs : :func:`analysis.distributions.preference_table` output.
    experiment : the panel's experiment.
    questions : row order (default: as in ``prefs``); the first is drawn on top.
    method_label, baseline_label : legend names (default baseline label: the experiment name).
    """
    ax = ax if ax is not None else _new_ax((8, 0.8 + 0.7 * prefs["question"].nunique()))
    sub = prefs[prefs["experiment"] == experiment]
    if sub.empty:
        raise ValueError(f"no preferences for experiment {experiment!r}")
    questions = list(questions) if questions is not None else list(dict.fromkeys(sub["question"]))
    names = _labels(method_label, baseline_label or experiment)
    wide = sub.pivot_table(index="question", columns="category", values="percent",
                           aggfunc="sum").reindex(index=questions, columns=list(CATEGORIES),
                                                  fill_value=0.0).fillna(0.0)
    y = np.arange(len(questions))[::-1]
    # Method to the right of centre, baseline to the left; "no difference" straddles 0.
    left = -(wide["no_difference"] / 2 + wide["slightly_baseline"] + wide["strongly_baseline"])
    start = left.to_numpy().copy()
    for category in reversed(CATEGORIES):  # strongly_baseline ... strongly_method, left to right
        width = wide[category].to_numpy()
        colour = PALETTE[category]
        ax.barh(y, width, left=start, height=0.62, color=colour, edgecolor="white",
                linewidth=0.8, label=names[category])
        for yi, xi, wi in zip(y, start, width, strict=True):
            if wi >= MIN_LABEL:
                ax.text(xi + wi / 2, yi, f"{wi:.1f}", ha="center", va="center", fontsize=8,
                        color=_text_colour(colour))
        start = start + width
    ax.axvline(0, color="0.25", linewidth=0.8, zorder=0)  # behind the bars and labels
    ax.set_yticks(y, questions)
    reach = max(100.0, float(np.abs(np.r_[left.to_numpy(), start]).max()))
    ax.set_xlim(-reach, reach)
    ticks = np.arange(-100, 101, 25)
    ax.set_xticks(ticks, [f"{abs(t)}" for t in ticks])
    ax.set_xlabel(f"% of answers  (\u2190 {baseline_label or experiment}   |   {method_label} \u2192)")
    ax.set_title(f"{method_label} vs {baseline_label or experiment}")
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    if legend:
        ax.legend(ncols=5, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.28),
                  frameon=False)
    return ax


def preference_figure(prefs: pd.DataFrame, stats: pd.DataFrame | None = None, *,
                      experiments: Sequence[str] | None = None, method_label: str = "method",
                      questions: Sequence[str] | None = None) -> Figure:
    """One :func:`plot_preferences` panel per experiment, N in each panel's caption.

    ``stats`` (:func:`analysis.stats.preference_stats` or ``net_preference`` output) supplies the
    numbers of participants and answers for the captions.
    """
    experiments = list(experiments or dict.fromkeys(prefs["experiment"]))
    n_q = prefs["question"].nunique()
    fig = Figure(figsize=(8.5, len(experiments) * (1.6 + 0.55 * n_q)), layout="constrained")
    axes = fig.subplots(len(experiments), 1, squeeze=False)[:, 0]
    for ax, experiment in zip(axes, experiments, strict=True):
        plot_preferences(prefs, experiment, ax=ax, method_label=method_label, questions=questions,
                         legend=False)
        if stats is not None:
            sub = stats[stats["experiment"] == experiment]
            n_p = int(sub["n_participants"].max())
            n_a = sorted(set(sub["n_answers"].astype(int)))
            answers = (f"{n_a[0]} answers per question" if len(n_a) == 1
                       else f"{min(n_a)}-{max(n_a)} answers per question")
            ax.set_title(f"Experiment {experiment}: {method_label} vs {experiment}   "
                         f"(N = {n_p} participants, {answers})", fontsize=10)
    order = list(reversed(CATEGORIES))  # legend left to right as the bars: baseline ... method
    handles = {c: Patch(color=PALETTE[c]) for c in order}
    names = _labels(method_label, "baseline")
    fig.legend([handles[c] for c in order], [names[c] for c in order], loc="outside lower center",
               ncols=5, fontsize=8, frameon=False)
    return fig


def plot_clips(clips: pd.DataFrame, experiment: str, *, ax: Axes | None = None) -> Axes:
    """Net preference (% method - % baseline) per clip, one bar per question.

    ``clips`` is :func:`analysis.distributions.clip_table` output.
    """
    sub = clips[clips["experiment"] == experiment]
    if sub.empty:
        raise ValueError(f"no clips for experiment {experiment!r}")
    names = sorted(dict.fromkeys(sub["clip"]))
    questions = list(dict.fromkeys(sub["question"]))
    ax = ax if ax is not None else _new_ax((7, 1.2 + 0.5 * len(names)))
    height = 0.8 / len(questions)
    colours = OKABE_ITO
    y = np.arange(len(names))[::-1]
    for j, question in enumerate(questions):
        q = sub[sub["question"] == question].set_index("clip").reindex(names)
        ax.barh(y + (len(questions) / 2 - j - 0.5) * height, q["net"], height=height * 0.95,
                color=colours[j % len(colours)], label=question)
    ax.axvline(0, color="0.25", linewidth=0.8)
    ax.set_yticks(y, names)
    ax.set_xlim(-100, 100)
    ax.set_xlabel("net preference for the method (percentage points)")
    n = sub["n_answers"]
    each = f"{n.min()}" if n.min() == n.max() else f"{n.min()}-{n.max()}"
    ax.set_title(f"{experiment}: per clip ({each} answers per clip and question)")
    ax.legend(fontsize=7, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.1),
              ncols=len(questions))
    return ax


def plot_participants(scores: pd.DataFrame, experiment: str, *, ax: Axes | None = None,
                      seed: int = 0) -> Axes:
    """Per-participant net preference (% method - % baseline of their answers), one dot each,
    with the mean per question.

    ``scores`` is :func:`analysis.stats.participant_scores` output.
    """
    sub = scores[scores["experiment"] == experiment].copy()
    if sub.empty:
        raise ValueError(f"no participants for experiment {experiment!r}")
    sub["net"] = 100 * (sub["n_method"] - sub["n_baseline"]) / sub["n"]
    questions = list(dict.fromkeys(sub["question"]))
    ax = ax if ax is not None else _new_ax((7, 1 + 0.8 * len(questions)))
    rng = np.random.default_rng(seed)
    y = np.arange(len(questions))[::-1]
    for yi, question in zip(y, questions, strict=True):
        net = sub.loc[sub["question"] == question, "net"].to_numpy()
        ax.scatter(net, yi + rng.uniform(-0.18, 0.18, net.size), s=14, color="#5e3c99",
                   alpha=0.6, linewidths=0)
        ax.plot([net.mean()] * 2, [yi - 0.3, yi + 0.3], color="black", linewidth=2)
    ax.axvline(0, color="0.25", linewidth=0.8, linestyle=":")
    ax.set_yticks(y, questions)
    ax.set_xlim(-105, 105)
    ax.set_xlabel("participant's net preference for the method (percentage points); bar = mean")
    ax.set_title(f"{experiment}: per participant (N = {sub['participant'].nunique()})")
    return ax


def plot_side_bias(bias: pd.DataFrame, *, ax: Axes | None = None) -> Axes:
    """P(answer favours side A) with its CI per experiment x question; 0.5 = no position bias.

    ``bias`` is :func:`analysis.stats.side_bias` output.
    """
    labels = [f"{e}\n{q}" for e, q in zip(bias["experiment"], bias["question"], strict=True)]
    ax = ax if ax is not None else _new_ax((max(5, 1.1 * len(labels)), 3.2))
    x = np.arange(len(labels))
    p = bias["p_favours_a"].to_numpy()
    err = np.vstack([p - bias["ci_low"].to_numpy(), bias["ci_high"].to_numpy() - p])
    ax.bar(x, p, color="#0072b2", width=0.6, yerr=err, capsize=3, ecolor="0.2")
    ax.axhline(0.5, color="#d55e00", linewidth=1, linestyle="--")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylim(0, 1)
    ax.set_ylabel("P(answer favours side A)")
    ax.set_title("Position bias (answers favouring a side; 95% CI)")
    return ax
