"""The demo's own checks and report: what was planted vs what the server and the analysis found."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from toolkit.demo.config import DemoResult


def planted_checks(sim: dict[str, Any], responses: Path, report_dir: Path) -> list[dict[str, Any]]:
    """Compare what the simulation planted with what the server and the analysis found.

    Planted workers are matched to exported participants through the server's salted worker
    hash (the same function the export uses), so nothing here trusts the analysis' own output.
    """
    import pandas as pd
    from sqlalchemy.orm import Session

    from study.server.db import make_engine, worker_hash_salt
    from study.server.export import worker_hash

    engine = make_engine(sim["db_url"])
    try:
        with Session(engine) as session:
            salt = worker_hash_salt(session)
    finally:
        engine.dispose()
    kind_of = {worker_hash(salt, "prolific", pid): kind for pid, kind in sim["planted"].items()}
    data = pd.read_csv(responses, dtype=str)
    parts = data.drop_duplicates("participant").set_index("participant")["worker_hash"]
    rule = pd.read_csv(report_dir / "exclusions.csv", dtype=str).set_index("participant")["rule"]
    groups: dict[str, list[str]] = {}
    for participant, wh in parts.items():
        groups.setdefault(kind_of.get(wh, "unknown"), []).append(str(rule.get(participant, "retained")))
    expect = {"observer": "retained", "observer_failed_catch": "catch", "catch_failer": "catch",
              "quitter": "incomplete"}
    checks = []
    for kind, want in expect.items():
        got = groups.get(kind, [])
        n_planted = sum(1 for k in sim["planted"].values() if k == kind)
        checks.append({"planted": kind, "n_planted": n_planted, "n_in_export": len(got),
                       "outcome": ", ".join(f"{r} x{got.count(r)}" for r in sorted(set(got))) or "-",
                       "expected": want, "ok": len(got) == n_planted and all(r == want for r in got)})
    dup_rows = int(parts.value_counts().max()) if len(parts) else 0
    checks.append({"planted": "second participation by demo000", "n_planted": 1, "n_in_export": dup_rows - 1,
                   "outcome": "refused by the server" if sim.get("duplicate_refused") else "ACCEPTED",
                   "expected": "refused by the server", "ok": bool(sim.get("duplicate_refused")) and dup_rows == 1})
    checks.append({"planted": "unknown participants", "n_planted": 0, "n_in_export": len(groups.get("unknown", [])),
                   "outcome": "-", "expected": "none", "ok": "unknown" not in groups})
    return checks


def write_demo_report(res: DemoResult, checks: list[dict[str, Any]]) -> Path:
    """``DIR/demo_report.md``: what was simulated, what was found, and the evaluation table."""
    import pandas as pd

    stats = pd.read_csv(res.report_dir / "stats.csv")
    flow = pd.read_csv(res.report_dir / "flow.csv", dtype="string").fillna("")
    lines = ["# b2f demo report", "",
             "Everything below was produced by `b2f demo` on the embedded default (synthetic world, "
             "procedural avatar, the shipped tiny B2F fine-tuned here and a converter trained here).", "",
             "## Simulated participants: planted vs found", "",
             "| planted | n planted | n in export | outcome | expected | ok |", "|---|---:|---:|---|---|---|"]
    lines += [f"| {c['planted']} | {c['n_planted']} | {c['n_in_export']} | {c['outcome']} | {c['expected']} | "
              f"{'yes' if c['ok'] else '**NO**'} |" for c in checks]
    lines += ["", "The retained participants are a **model observer, not people**: each answer is an "
              "ordinal-logistic function of the stimulus audit's between-side differences (face motion, "
              "body-face coupling, catch jerk) with observer noise and a per-participant side bias and "
              "lapse rate (docs/audit.md). The catch-failers, the quitter and the duplicate are planted.", "",
              "## Participant flow (analysis)", "", "| " + " | ".join(flow.columns) + " |",
              "|" + "---|" * len(flow.columns)]
    lines += ["| " + " | ".join(str(v).removesuffix(".0") for v in row) + " |" for row in flow.itertuples(index=False)]
    lines += ["", "## Net preference for the aligned face (retained participants)", "",
              "| experiment | question | answers | participants | net (95 % CI) | Wilcoxon p (Holm) |", "|---|---|---:|---:|---|---|"]
    for r in stats.itertuples(index=False):
        lines.append(f"| {r.experiment} | {r.question} | {r.n_answers} | {r.n_participants} | "
                     f"{r.net:+.1f} ({r.net_ci_low:+.1f}, {r.net_ci_high:+.1f}) | {r.wilcoxon_p_holm:.3g} |")
    lines += tournament_section(res)
    ev = pd.read_csv(res.evaluation)
    lines += ["", "## The model on held-out clips, beside the linear anchor (`b2f evaluate`)", ""]
    lines += anchor_verdict(ev)
    lines += ["| " + " | ".join(ev.columns) + " |", "|" + "---|" * len(ev.columns)]
    lines += ["| " + " | ".join(f"{v:.4f}" if isinstance(v, float) else str(v) for v in row) + " |"
              for row in ev.itertuples(index=False)]
    lines += audit_section(res)
    lines += ["", f"Full analysis report: [{res.report_dir / 'report.html'}]({res.report_dir / 'report.html'})",
              f"Contact sheet: {res.package / 'contact_sheet.png'}", ""]
    out = res.out / "demo_report.md"
    out.write_text("\n".join(lines))
    return out


def tournament_section(res: DemoResult) -> list[str]:
    """The captured-face tournament's ranking (Bradley-Terry, retained participants) beside the
    model observer's predicted one: the natural-motion anchor, as GENEA's studies report it."""
    import pandas as pd

    bt_path = res.report_dir / "bradley_terry.csv"
    if not bt_path.is_file():
        return []
    bt = pd.read_csv(bt_path)
    pred_path = None if res.prediction is None else res.prediction.with_name("ranking.csv")
    pred = pd.read_csv(pred_path) if pred_path is not None and pred_path.is_file() else None
    lines = ["", "## Captured face vs B2F vs a static face (tournament on BEAT2 windows)", "",
             "The `truth` side is the recording's captured face (BEAT2, speaker 2), shown through the embedded "
             "converter (no `mat_final.npy` here: a stand-in, docs/captured_faces.md); B2F is styled by the same "
             "speaker's captured face. Bradley-Terry scores of the simulated participants' answers, and the model "
             "observer's predicted ranking:", "",
             "| question | rank | system | score (95 % CI) | predicted rank | predicted score |",
             "|---|---:|---|---|---:|---:|"]
    for r in bt.sort_values(["question", "rank"]).itertuples(index=False):
        p = None if pred is None else pred[(pred.question == r.question) & (pred.system == r.system)]
        prank, pscore = ("-", "-") if p is None or p.empty else (int(p.iloc[0]["rank"]), f"{p.iloc[0]['score']:+.2f}")
        lines.append(f"| {r.question} | {int(r.rank)} | {r.system} | {r.score:+.2f} ({r.ci_low:+.2f}, {r.ci_high:+.2f})"
                     f" | {prank} | {pscore} |")
    return lines


def anchor_verdict(ev) -> list[str]:
    """One sentence comparing the model's row with the ridge anchor's (same clips, same protocol)."""
    model, ridge = ev[ev.variant != "ridge"], ev[ev.variant == "ridge"]
    if model.empty or ridge.empty:
        return []
    m, r = model.iloc[0], ridge.iloc[0]
    verdict = "beats" if m.l2_aligned < r.l2_aligned else "does **not** beat"
    return [f"B2F {verdict} the ridge anchor: ℓ2 aligned {m.l2_aligned:.4f} vs {r.l2_aligned:.4f} "
            f"({m.l2_aligned / r.l2_aligned:.2f} ×); aligned / deranged {m.l2_aligned / m.l2_deranged:.2f} "
            f"(ridge {r.l2_aligned / r.l2_deranged:.2f}); motion amplitude {m.amplitude:.2f} "
            f"(ridge {r.amplitude:.2f}){motion_clause(m, r)}.", ""]


def motion_clause(m, r) -> str:
    """The offset/motion split of the two rows, where the table has it (older caches do not)."""
    cols = ["l2_offset", "l2_motion", "l2_motion_still"]
    if not set(cols) <= set(m.index) or m[cols].isna().any():
        return ""
    return (f"; resting-face error {m.l2_offset:.4f} (ridge {r.l2_offset:.4f}), motion error "
            f"{m.l2_motion:.4f} (ridge {r.l2_motion:.4f}; a face that does not move {m.l2_motion_still:.4f})")


def audit_section(res: DemoResult) -> list[str]:
    """The stimulus audit's summary line and figure, and the model observer's predicted result."""
    import pandas as pd

    if res.audit is None or res.prediction is None:
        return []
    import json

    summary = json.loads((res.audit / "audit.json").read_text())["summary"]
    pred = pd.read_csv(res.prediction)
    lines = ["", "## Stimulus audit (`b2f study audit`)", "", summary, "",
             f"![audit]({res.audit / 'audit.png'})", "",
             "## Predicted result (`b2f study predict`: the model observer, not people)", "",
             "| experiment | question | predicted net (95 % CI) | N for 80 % power |", "|---|---|---|---:|"]
    for r in pred.itertuples(index=False):
        n = "> 256" if pd.isna(r.n_for_80_power) else str(int(r.n_for_80_power))
        lines.append(f"| {r.experiment} | {r.question} | {r.net:+.1f} ({r.ci_low:+.1f}, {r.ci_high:+.1f}) | {n} |")
    return lines
