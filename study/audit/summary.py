"""The audit's short Markdown summary (``PKG/audit/summary.md``)."""

from __future__ import annotations

import pandas as pd

from study.audit.ood import ood_line

_SHOWN = ("pair", "face_std_method", "face_std_baseline", "face_distance", "coupling_method",
          "coupling_baseline", "screen_energy_method", "screen_energy_baseline", "jerk_ratio", "flags")


def _cell(v) -> str:
    if isinstance(v, float):
        return "–" if v != v else f"{v:.3f}"
    return str(v) or "–"


def summary_markdown(table: pd.DataFrame, line: str) -> str:
    """Title, the summary line, the flagged pairs, and one table per experiment (and catches)."""
    lines = ["# Stimulus audit", "", line, "",
             "Measures and flags: docs/audit.md. Figure: audit.png. Every row: audit.csv.", ""]
    ood = ood_line(table.attrs.get("ood", {}))
    if ood:
        lines += ["## Out of the model's range", "", f"**Warning**: {ood}. Train the model on bodies like these "
                  "(docs/model.md, real-body world) or check the clips.", ""]
    flagged = table[table["flags"] != ""]
    if len(flagged):
        lines += ["## Flagged pairs", ""]
        lines += [f"- `{r.pair}`: {r.flags.replace(';', ', ')}" for r in flagged.itertuples()]
        lines.append("")
    for exp, rows in table.groupby(table["experiment"].replace("", "(catch)"), sort=False):
        lines += [f"## {exp}", "", "| " + " | ".join(_SHOWN) + " |", "|" + "---|" * len(_SHOWN)]
        lines += ["| " + " | ".join(_cell(getattr(r, c)) for c in _SHOWN) + " |" for r in rows.itertuples()]
        lines.append("")
    return "\n".join(lines)
