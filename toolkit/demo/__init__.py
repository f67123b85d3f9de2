"""``b2f demo --out DIR``: the whole pipeline on the embedded default, end to end.

1. a synthetic Motion-X-format world (training clips, and a separate world for the study);
2. a ``tiny`` B2F and a FLAME->ARKit converter trained on it;
3. the aligned / deranged / static evaluation table on held-out clips;
4. a study package with both of the paper's experiments on captured bodies, a tournament of the
   captured face (BEAT2), B2F and a static face on captured body + face windows, and step-motion
   catch trials;
   then the stimulus audit of the package and the model observer's predicted result;
5. the real HIT server on a free local port, with simulated participants answering through the
   same JSON API the page uses (mostly model observers answering from the audit, not people; some
   fail the catch trials; one quits half-way; one worker tries to take part twice);
6. the responses exported and analysed (report, figures);
7. a summary of where everything is, and the command that serves the study in a browser.

Each step records a stamp of its inputs in ``DIR/demo_state.json``; a rerun skips every step whose
inputs and outputs are unchanged.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from toolkit.demo.cache import STATE_FILE, StepCache, _timed
from toolkit.demo.config import DemoConfig, DemoResult
from toolkit.demo.crowd import (
    RunningServer,
    free_port,
    make_policy,
    simulate_participants,
    stimulus_index,
)
from toolkit.demo.report import planted_checks, write_demo_report
from toolkit.demo.steps import (
    analyze,
    audit_and_predict,
    build_package,
    captured_windows,
    evaluate_model,
    make_worlds,
    train_models,
    write_study_toml,
)

__all__ = [
    "STATE_FILE", "DemoConfig", "DemoResult", "RunningServer", "StepCache", "analyze", "audit_and_predict", "build_package",
    "captured_windows", "evaluate_model", "free_port", "main", "make_policy", "make_worlds", "planted_checks", "print_summary",
    "run_demo", "simulate_participants", "stimulus_index", "train_models", "write_demo_report", "write_study_toml",
]


def run_demo(cfg: DemoConfig) -> DemoResult:
    """Run every step (skipping the ones that are up to date) and return the paths."""
    cfg.out.mkdir(parents=True, exist_ok=True)
    cache = StepCache(cfg.out)
    t: dict[str, float] = {}
    world, study_world = _timed(t, "1 synthetic data", lambda: make_worlds(cfg, cache))
    ckpt, converter = _timed(t, "2 training", lambda: train_models(cfg, cache, world))
    evaluation = _timed(t, "3 evaluation", lambda: evaluate_model(cfg, cache, ckpt, study_world))
    captured = captured_windows(cfg, cache)
    toml = write_study_toml(cfg, study_world, ckpt, converter, captured)
    package = _timed(t, "4 study build", lambda: build_package(cfg, toml))
    audit, prediction = _timed(t, "4b audit and prediction", lambda: audit_and_predict(cfg, package, cache))
    responses, sim = _timed(t, "5 simulated participants", lambda: simulate_participants(cfg, package))
    report_dir = _timed(t, "6 analysis", lambda: analyze(cfg, responses, package))
    res = DemoResult(cfg.out, world, study_world, ckpt, converter, evaluation, package, responses,
                     report_dir, t, sim)
    res.audit, res.prediction = audit, prediction
    res.checks = planted_checks(sim, responses, report_dir)
    res.demo_report = write_demo_report(res, res.checks)
    return res


def print_summary(res: DemoResult) -> None:
    rows = [
        ("synthetic training world", res.world),
        ("synthetic study clips", res.study_world),
        ("B2F checkpoint (tiny)", res.checkpoint),
        ("FLAME->ARKit converter", res.converter),
        ("evaluation table", res.evaluation),
        ("study package (videos)", res.package / "videos"),
        ("contact sheet", res.package / "contact_sheet.png"),
        ("stimulus audit", res.audit),
        ("predicted result (model observer)", res.prediction),
        ("responses", res.responses),
        ("demo report", res.demo_report),
        ("analysis report", res.report_dir / "report.html"),
        ("figures", res.report_dir),
    ]
    width = max(len(k) for k, _ in rows)
    print("\nb2f demo finished. Where everything is:")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    print("\nTimings (s): " + ", ".join(f"{k}: {v}" for k, v in res.timings_s.items()))
    print("\nPlanted vs found:")
    for c in res.checks:
        print(f"  {'ok ' if c['ok'] else 'NO '} {c['planted']}: {c['outcome']} (expected {c['expected']})")
    print("\nTake the study yourself in a browser:")
    print(f"  .venv/bin/b2f study serve {res.package} --port 8000   # then open the local link it prints")


def _path_or_none(text: str) -> Path | None:
    return None if text.lower() == "none" else Path(text)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="b2f demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder (default demo_out)")
    defaults = DemoConfig(out=Path("."))
    for name, value in asdict(defaults).items():
        if name == "out":
            continue
        if name == "init_from":
            p.add_argument("--init-from", type=_path_or_none, default=value,
                           help="B2F checkpoint to fine-tune (default: the shipped one; 'none' = train from scratch)")
            continue
        p.add_argument("--" + name.replace("_", "-"), type=type(value), default=value)
    args = p.parse_args(argv)
    cfg = DemoConfig(**{k: v for k, v in vars(args).items()})
    t0 = time.perf_counter()
    res = run_demo(cfg)
    res.timings_s["total"] = round(time.perf_counter() - t0, 1)
    print_summary(res)
    return 0 if all(c["ok"] for c in res.checks) else 1
