"""The whole analysis in one call, and the report written to a folder.

``write_report(source, out_dir)`` writes ``preferences.csv``, ``stats.csv``, ``exclusions.csv``,
``flow.csv``, ``flow_by_experiment.csv``, ``overlap.csv``, ``side_bias.csv``, ``clips.csv``, ``participants.csv``,
``figures/*.png|svg``, ``report.md`` and a self-contained ``report.html``.
"""

from __future__ import annotations

import base64
import html
import io
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import pandas as pd
from matplotlib.figure import Figure

from analysis import multisystem, plots
from analysis.designs import Designs, infer_designs, read_designs
from analysis.distributions import clip_table, preference_table
from analysis.exclude import DEFAULT_RULES, Exclusions, apply_exclusions, describe_rule
from analysis.load import Source, load_responses
from analysis.provenance import PROVENANCE_COLUMNS, provenance_table, read_provenance
from analysis.remap import remap_responses
from analysis.stats import participant_scores, preference_stats, side_bias
from contracts.files import atomic_write_bytes

log = logging.getLogger(__name__)


@dataclass
class AnalysisSettings:
    """Every choice the analysis makes; written into the methods text."""

    rules: Sequence[str] = DEFAULT_RULES
    n_boot: int = 2000
    seed: int = 0
    ci: float = 0.95
    zero_method: str = "wilcox"
    holm_family: str = "experiment"
    model: bool = True
    method_label: str = "method"
    #: the study's manifest.json (or package folder), or its :class:`Designs`: the designs and
    #: sides of tournament experiments
    manifest: str | os.PathLike | Designs | None = None


@dataclass
class AnalysisResult:
    """Tidy tables of one analysis (see :func:`analyze`)."""

    settings: AnalysisSettings
    responses: pd.DataFrame
    exclusions: Exclusions
    preferences: pd.DataFrame
    stats: pd.DataFrame
    side_bias: pd.DataFrame
    clips: pd.DataFrame
    participants: pd.DataFrame
    figures: dict[str, Figure] = field(default_factory=dict)
    #: tournaments and appropriateness experiments (analysis.multisystem)
    multi: multisystem.MultiSystem = field(default_factory=multisystem.MultiSystem)
    #: what each compared system is, from the manifest (analysis.provenance; empty without one)
    systems: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(PROVENANCE_COLUMNS)))


def _provenance(manifest: Any, designs: Designs) -> pd.DataFrame:
    """The systems table of the multi-system experiments, when ``manifest`` is a manifest path."""
    if manifest is None or isinstance(manifest, Designs):
        return pd.DataFrame(columns=list(PROVENANCE_COLUMNS))
    compared = {e: s for e, s in designs.systems.items() if designs.design(e) != "pairwise"}
    return provenance_table(compared, read_provenance(manifest))


def analyze(source: Source | pd.DataFrame, settings: AnalysisSettings | None = None, *,
            table: str = "responses", query: Any | None = None, **overrides) -> AnalysisResult:
    """Load (and validate) once, re-map A/B to the method's side once, exclude, and compute every
    table of the report.

    Parameters
    ----------
    source : anything :func:`analysis.load.load_responses` reads (CSV path, DataFrame, DB URL).
    settings : :class:`AnalysisSettings`; keyword ``overrides`` replace its fields
        (``rules=..., n_boot=..., seed=...``).
    table, query : the database table or query (see :func:`analysis.load.load_responses`).
    """
    unknown = sorted(set(overrides) - {f.name for f in fields(AnalysisSettings)})
    if unknown:
        raise ValueError(f"unknown analysis setting(s): {', '.join(unknown)}")
    cfg = replace(settings or AnalysisSettings(), **overrides)
    cfg.rules = tuple(cfg.rules)
    responses = remap_responses(load_responses(source, table=table, query=query))
    excl = apply_exclusions(responses, cfg.rules)
    kept = excl.retained
    if not (kept["kind"] == "main").any():
        raise ValueError("no main-trial answers left after the exclusions "
                         f"({', '.join(cfg.rules)})")
    main = kept[kept["kind"] == "main"]
    declared = (cfg.manifest if isinstance(cfg.manifest, Designs) or cfg.manifest is None
                else read_designs(cfg.manifest))
    designs = infer_designs(main, declared)
    pairwise_main, multi = multisystem.analyze_multisystem(
        main, designs, n_boot=cfg.n_boot, seed=cfg.seed, ci=cfg.ci, method_label=cfg.method_label)
    paired = kept[(kept["kind"] != "main") | kept.index.isin(pairwise_main.index)]
    stats = (preference_stats(paired, zero_method=cfg.zero_method, n_boot=cfg.n_boot,
                              seed=cfg.seed, ci=cfg.ci, holm_family=cfg.holm_family,
                              model=cfg.model)
             if not pairwise_main.empty else pd.DataFrame(columns=["experiment", "question"]))
    return AnalysisResult(
        settings=cfg, responses=responses, exclusions=excl,
        preferences=preference_table(paired), stats=stats,
        side_bias=side_bias(kept, ci=cfg.ci), clips=clip_table(paired),
        participants=participant_scores(paired), multi=multi, systems=_provenance(cfg.manifest, designs))


def make_figures(result: AnalysisResult) -> dict[str, Figure]:
    """Figures by file stem: ``preferences``, ``clips_<exp>``, ``participants_<exp>``, ``side_bias``."""
    label = result.settings.method_label
    figs = {"preferences": plots.preference_figure(result.preferences, result.stats,
                                                   method_label=label)} if not result.stats.empty else {}
    for experiment in dict.fromkeys(result.preferences["experiment"]):
        figs[f"clips_{experiment}"] = plots.plot_clips(result.clips, experiment).figure
        figs[f"participants_{experiment}"] = plots.plot_participants(
            result.participants, experiment, seed=result.settings.seed).figure
    figs["side_bias"] = plots.plot_side_bias(result.side_bias).figure
    figs.update(multisystem.figures(result.multi, result.settings.ci))
    return figs


# ----------------------------------------------------------------------------- writing

def _write_csv(df: pd.DataFrame, path: Path) -> None:
    atomic_write_bytes(path, df.to_csv(index=False, lineterminator="\n").encode())


def _figure_bytes(fig: Figure, fmt: str) -> bytes:
    buf = io.BytesIO()
    metadata = {"Date": None} if fmt == "svg" else {"Software": None}
    fig.savefig(buf, format=fmt, dpi=150, metadata=metadata)
    return buf.getvalue()


def _fmt_p(p: float) -> str:
    if pd.isna(p):
        return "–"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _p_eq(p: float) -> str:
    text = _fmt_p(p)
    return f"p {text}" if text.startswith("<") else f"p = {text}"


def _ci(lo: float, hi: float, digits: int = 1) -> str:
    return "–" if pd.isna(lo) else f"[{lo:.{digits}f}, {hi:.{digits}f}]"


def summary_table(stats: pd.DataFrame) -> pd.DataFrame:
    """The per-question table of the report, formatted as strings."""
    rows = []
    for r in stats.to_dict("records"):
        row = {
            "experiment": r["experiment"], "question": r["question"],
            "N (answers)": f"{r['n_participants']} ({r['n_answers']})",
            "% method / none / baseline":
                f"{r['pct_method']:.1f} / {r['pct_no_difference']:.1f} / {r['pct_baseline']:.1f}",
            "net [95% CI]": f"{r['net']:+.1f} {_ci(r['net_ci_low'], r['net_ci_high'])}",
            "Wilcoxon W, p (Holm)": f"{r['wilcoxon_W']:g}, {_fmt_p(r['wilcoxon_p'])} "
                                    f"({_fmt_p(r['wilcoxon_p_holm'])})",
            "r_rb [95% CI]": f"{r['rank_biserial']:+.2f} "
                             f"{_ci(r['rb_ci_low'], r['rb_ci_high'], 2)}",
            "sign +/−/0, p (Holm)": f"{r['sign_n_pos']}/{r['sign_n_neg']}/{r['sign_n_tie']}, "
                                    f"{_fmt_p(r['sign_p'])} ({_fmt_p(r['sign_p_holm'])})",
        }
        if "model_beta" in r:
            row["ordinal β [95% CI], p (Holm)"] = (
                f"{r['model_beta']:+.2f} {_ci(r['model_ci_low'], r['model_ci_high'], 2)}, "
                f"{_fmt_p(r['model_p'])} ({_fmt_p(r['model_p_holm'])})"
                if pd.notna(r["model_beta"]) else f"– ({r['model_note']})")
        rows.append(row)
    return pd.DataFrame(rows)


def _flow_wide(flow: pd.DataFrame) -> pd.DataFrame:
    """Per-experiment flow as one row per step and ``remaining`` (``excluded``) per experiment."""
    cell = flow["remaining"].astype(str) + flow["excluded"].map(
        lambda v: "" if pd.isna(v) else f" (−{v})")
    wide = flow.assign(cell=cell).pivot(index="step", columns="experiment", values="cell")
    order = list(dict.fromkeys(flow["step"]))
    return wide.reindex(index=order, columns=list(dict.fromkeys(flow["experiment"]))
                        ).rename_axis(columns=None).reset_index()


def _md_table(df: pd.DataFrame) -> str:
    cells = [[str(c) for c in df.columns]] + [
        ["" if pd.isna(v) else str(v) for v in row] for row in df.itertuples(index=False)]
    lines = ["| " + " | ".join(cells[0]) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in cells[1:]]
    return "\n".join(lines)


def methods_text(result: AnalysisResult) -> list[str]:
    """Paragraphs describing exactly what was done (with the numbers of this analysis)."""
    s = result.settings
    flow = result.exclusions.flow
    recruited = int(flow.loc[flow["step"] == "recruited", "remaining"].iloc[0])
    retained = int(flow.loc[flow["step"] == "retained", "remaining"].iloc[0])
    rule_text = "; ".join(f"{spec} ({describe_rule(spec)})" for spec in s.rules) or "none"
    level = int(round(100 * s.ci))
    holm_scope = ("the questions of each experiment" if s.holm_family == "experiment"
                  else "all experiment × question tests")
    paras = [
        f"**Participants.** {recruited} participants were recruited; exclusion rules were "
        f"applied in this declared order, each evaluated on every participant: {rule_text}. "
        f"A participant is counted under the first rule they fail; the overlap of rules is "
        f"listed in full. {retained} participants were retained.",
        "**Responses.** Each answer on the five-point A/B scale was re-mapped to the method's "
        "side using the side that showed the method (strongly/slightly method, no difference, "
        "slightly/strongly baseline; scores +2 … −2). Only main trials enter the analysis; "
        "catch trials serve only for exclusion.",
        f"**Net preference.** % of answers favouring the method minus % favouring the baseline, "
        f"with a {level}% percentile CI from a cluster bootstrap that resamples participants "
        f"with replacement ({s.n_boot} resamples, seed {s.seed}).",
        f"**Tests.** The unit of analysis is the participant. Per experiment and question, each "
        f"participant's mean score was tested against 0 with a two-sided Wilcoxon signed-rank "
        f"test (zero method '{s.zero_method}'"
        + (": participants with a mean of exactly 0 are dropped" if s.zero_method == "wilcox"
           else "") +
        "; exact p-values from the sign-flip permutation distribution of R+ given the "
        "observed ranks, midranks for ties, which equals scipy.stats.wilcoxon's exact method "
        "without ties and its exhaustive permutation method with ties; above 200 "
        "participants, scipy's tie-corrected normal approximation). A sign test (exact binomial, p = 0.5) was run on "
        "each participant's net sign (more answers for the method than for the baseline, or "
        "fewer; ties dropped). The effect size is the matched-pairs rank-biserial correlation "
        f"(Kerby, 2014) with a {level}% participant-bootstrap CI.",
    ]
    if s.model:
        paras.append(
            "**Ordinal model.** A cumulative-logit (proportional-odds) model of the raw A/B "
            "answer with the method's side (+1 = A, −1 = B) as predictor (statsmodels "
            "OrderedModel); the thresholds absorb any position bias and β is the shift of the "
            "latent preference towards the method (exp(β) a cumulative odds ratio). Standard "
            "errors are cluster-robust (sandwich) with participants as clusters, so repeated "
            "answers of one participant are not treated as independent. Clips (few) are not "
            "used as clusters; per-clip results are shown in the figures. The model is not "
            "reported with fewer than 10 participants or under separation.")
    paras.append(
        f"**Multiplicity.** p-values were Holm-adjusted (Holm's step-down method, "
        f"statsmodels.stats.multitest.multipletests with method='holm') across {holm_scope}, "
        "separately for each test.")
    paras.append(
        "**Position bias.** The proportion of side-favouring answers that favoured side A, "
        f"with an exact binomial test against 0.5 and a {level}% Clopper–Pearson CI (answers "
        "treated as independent; the method's side was randomized).")
    return paras


def results_text(result: AnalysisResult) -> list[str]:
    """One sentence per experiment x question with the numbers a results section reports."""
    label = result.settings.method_label
    level = int(round(100 * result.settings.ci))
    out = []
    for r in result.stats.to_dict("records"):
        text = (f"**{r['experiment']} – {r['question']}** ({r['n_participants']} participants, "
                f"{r['n_answers']} answers): {r['pct_method']:.1f}% of answers favoured "
                f"{label}, {r['pct_baseline']:.1f}% the {r['experiment']} baseline and "
                f"{r['pct_no_difference']:.1f}% reported no difference (net {r['net']:+.1f} "
                f"points, {level}% CI {_ci(r['net_ci_low'], r['net_ci_high'])}); Wilcoxon "
                f"W = {r['wilcoxon_W']:g}, {_p_eq(r['wilcoxon_p'])} (Holm "
                f"{_fmt_p(r['wilcoxon_p_holm'])}), r_rb = {r['rank_biserial']:+.2f} "
                f"{_ci(r['rb_ci_low'], r['rb_ci_high'], 2)}")
        if "model_beta" in r and pd.notna(r["model_beta"]):
            text += (f"; ordinal model β = {r['model_beta']:+.2f} "
                     f"{_ci(r['model_ci_low'], r['model_ci_high'], 2)}")
        out.append(text + ".")
    return out


def _caption(result: AnalysisResult) -> str:
    st = result.stats
    parts = [f"{e}: N = {int(g['n_participants'].max())} participants, "
             f"{int(g['n_answers'].max())} answers per question"
             for e, g in st.groupby("experiment", sort=False)]
    return ("Diverging stacked bars of the answers, centred on “no difference”; "
            "percentages in the segments. " + "; ".join(parts) + ".")


def render_markdown(result: AnalysisResult, figure_dir: str = "figures") -> str:
    """``report.md`` text; figures are linked from ``figure_dir``."""
    lines = ["# Perceptual study: analysis report", ""]
    lines += ["## Participant flow", "", _md_table(result.exclusions.flow), "",
              "Overlap of the exclusion rules (participants per combination of failed rules):",
              "", _md_table(result.exclusions.overlap), "",
              "Per experiment (participants with main answers in it):", "",
              _md_table(_flow_wide(result.exclusions.flow_by_experiment)), ""]
    lines += ["## Preferences per question", "", _md_table(summary_table(result.stats)), "",
              "Net = % method − % baseline (percentage points). r_rb = matched-pairs "
              "rank-biserial correlation. Holm-adjusted p in parentheses.", ""]
    lines += ["## Results", ""] + [p + "\n" for p in results_text(result)]
    lines += _multi_markdown(result)
    lines += ["## Figures", ""]
    if "preferences" in result.figures:
        lines += [f"![preferences]({figure_dir}/preferences.png)", "", f"*{_caption(result)}*", ""]
    for name in result.figures:
        if name != "preferences":
            lines += [f"![{name}]({figure_dir}/{name}.png)", ""]
    lines += ["## Position bias", "", _md_table(result.side_bias.round(3)), ""]
    lines += ["## Methods", ""] + [p + "\n" for p in methods_text(result)]
    lines += [p + "\n" for p in _multi_methods(result)]
    return "\n".join(lines)


def _multi_methods(result: AnalysisResult) -> list[str]:
    s = result.settings
    return multisystem.methods_paragraphs(result.multi, s.n_boot, s.seed, s.ci)


def _multi_sections(result: AnalysisResult) -> list[tuple[str, pd.DataFrame, str]]:
    """(heading, table, note) of the multi-system results present."""
    ms = result.multi
    out = []
    if not ms.bradley_terry.empty:
        out += [("Tournaments: Bradley–Terry scores", multisystem.score_table(ms),
                 "Scores in logits (mean 0; Davidson ties), 95% participant-bootstrap intervals; "
                 "rank 1 = best."),
                ("Tournaments: pairwise differences", multisystem.pairwise_table(ms),
                 "Δ = score difference; bootstrap p, Holm-adjusted over the pairs of each question.")]
    if not ms.appropriateness.empty:
        out.append(("Appropriateness (matched vs mismatched face)",
                    multisystem.appropriateness_summary(ms),
                    "% of non-tie votes for the matched face (50% = chance); MAS = mean "
                    "appropriateness score (+2 … −2)."))
    if not result.systems.empty:
        out.append(("Systems compared", result.systems.astype(object).where(result.systems.notna(), "–"),
                    "From the package's manifest: each system's kind, B2F checkpoint and ARKit converter "
                    "SHA-256, ridge anchor world hash, truth face source, and the system a misaligned one "
                    "borrows from."))
    return out


def _multi_markdown(result: AnalysisResult) -> list[str]:
    lines = []
    for heading, df, note in _multi_sections(result):
        lines += [f"## {heading}", "", _md_table(df), "", note, ""]
    return lines


def _md_inline(text: str) -> str:
    """Escape, then turn ``**bold**`` into ``<strong>``."""
    parts = html.escape(text).split("**")
    return "".join(f"<strong>{p}</strong>" if i % 2 else p for i, p in enumerate(parts))


def render_html(result: AnalysisResult, pngs: dict[str, bytes]) -> str:
    """Self-contained ``report.html`` (figures embedded as base64 PNG)."""
    def table(df: pd.DataFrame) -> str:
        shown = df.astype(object).where(df.notna(), "")  # na_rep misses pd.NA of Int64
        return shown.to_html(index=False, border=0, classes="t")

    def img(name: str) -> str:
        data = base64.b64encode(pngs[name]).decode()
        return f'<img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'

    body = ["<h1>Perceptual study: analysis report</h1>", "<h2>Participant flow</h2>",
            table(result.exclusions.flow), "<p>Overlap of the exclusion rules:</p>",
            table(result.exclusions.overlap),
            "<p>Per experiment (participants with main answers in it):</p>",
            table(_flow_wide(result.exclusions.flow_by_experiment)),
            "<h2>Preferences per question</h2>",
            table(summary_table(result.stats)),
            "<p>Net = % method − % baseline (percentage points). r_rb = matched-pairs "
            "rank-biserial correlation. Holm-adjusted p in parentheses.</p>",
            "<h2>Results</h2>", *[f"<p>{_md_inline(p)}</p>" for p in results_text(result)],
            ]
    for heading, df, note in _multi_sections(result):
        body += [f"<h2>{html.escape(heading)}</h2>", table(df), f"<p>{html.escape(note)}</p>"]
    body.append("<h2>Figures</h2>")
    if "preferences" in pngs:
        body.append(f"<figure>{img('preferences')}<figcaption>"
                    f"{html.escape(_caption(result))}</figcaption></figure>")
    body += [f"<figure>{img(n)}</figure>" for n in pngs if n != "preferences"]
    body += ["<h2>Position bias</h2>", table(result.side_bias.round(3)), "<h2>Methods</h2>"]
    body += [f"<p>{_md_inline(p)}</p>" for p in methods_text(result) + _multi_methods(result)]
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
             "table.t{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}"
             "table.t td,table.t th{border:1px solid #bbb;padding:3px 6px}"
             "img{max-width:100%}figcaption{font-style:italic;font-size:0.9em}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>Analysis report</title><style>{style}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def write_report(source: Source | pd.DataFrame, out_dir: str | os.PathLike,
                 settings: AnalysisSettings | None = None, *, table: str = "responses",
                 query: Any | None = None, **overrides) -> AnalysisResult:
    """Run :func:`analyze` and write every output file into ``out_dir`` (created if needed).

    Parameters
    ----------
    source : CSV path, DataFrame or database URL (see :func:`analysis.load.load_responses`),
        read and validated once.
    out_dir : output folder; existing report files in it are replaced (each atomically).
    settings, overrides : see :func:`analyze` (``rules``, ``n_boot``, ``seed``, ``zero_method``,
        ``holm_family``, ``ci``, ``model``, ``method_label``).

    Returns
    -------
    The :class:`AnalysisResult` (with ``figures`` filled in).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out}: exists and is not a folder")
    result = analyze(source, settings, table=table, query=query, **overrides)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    _write_csv(result.preferences, out / "preferences.csv")
    _write_csv(result.stats, out / "stats.csv")
    _write_csv(result.exclusions.exclusions, out / "exclusions.csv")
    _write_csv(result.exclusions.flow, out / "flow.csv")
    _write_csv(result.exclusions.overlap, out / "overlap.csv")
    _write_csv(result.exclusions.flow_by_experiment, out / "flow_by_experiment.csv")
    _write_csv(result.side_bias, out / "side_bias.csv")
    _write_csv(result.clips, out / "clips.csv")
    _write_csv(result.participants, out / "participants.csv")
    if not result.multi.bradley_terry.empty:
        _write_csv(result.multi.bradley_terry, out / "bradley_terry.csv")
        _write_csv(result.multi.win_rates, out / "win_rates.csv")
        _write_csv(result.multi.pairwise, out / "bt_pairwise.csv")
    if not result.multi.appropriateness.empty:
        _write_csv(result.multi.appropriateness, out / "appropriateness.csv")
    if not result.systems.empty:
        _write_csv(result.systems, out / "systems.csv")
    result.figures = make_figures(result)
    pngs = {}
    for name, fig in result.figures.items():
        pngs[name] = _figure_bytes(fig, "png")
        atomic_write_bytes(out / "figures" / f"{name}.png", pngs[name])
        atomic_write_bytes(out / "figures" / f"{name}.svg", _figure_bytes(fig, "svg"))
    atomic_write_bytes(out / "report.md", render_markdown(result).encode())
    atomic_write_bytes(out / "report.html", render_html(result, pngs).encode())
    log.info("wrote the report to %s", out)
    return result
