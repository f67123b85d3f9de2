"""``b2f demo --out DIR``: the whole pipeline on the embedded default, end to end.

1. a synthetic Motion-X-format world (training clips, and a separate world for the study);
2. a ``tiny`` B2F and a FLAME->ARKit converter trained on it;
3. the aligned / deranged / static evaluation table on held-out clips;
4. a study package with both of the paper's experiments and step-motion catch trials;
5. the real HIT server on a free local port, with simulated participants answering through the
   same JSON API the page uses (mostly a mild preference for the aligned face; some fail the catch
   trials; one quits half-way; one worker tries to take part twice);
6. the responses exported and analysed (report, figures);
7. a summary of where everything is, and the command that serves the study in a browser.

Each step records a stamp of its inputs in ``DIR/demo_state.json``; a rerun skips every step whose
inputs and outputs are unchanged.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import random
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from b2f.files import atomic_write_text, sha256_file

log = logging.getLogger(__name__)

STATE_FILE = "demo_state.json"


@dataclass
class DemoConfig:
    """Sizes of the demo (the defaults finish in about 10 minutes on 2 CPU cores)."""

    out: Path
    seed: int = 0
    train_clips: int = 160
    clip_seconds: float = 10.0
    train_steps: int = 300
    train_batch: int = 16
    arkit_steps: int = 1500
    study_clips: int = 4  # main clips per experiment
    stimulus_seconds: float = 4.0
    render_size: int = 320
    participants_per_experiment: int = 12
    catch_failers_per_experiment: int = 2
    workers: int = 2
    serve_port: int = 0  # 0 = a free port


@dataclass
class DemoResult:
    """Paths of what the demo made."""

    out: Path
    world: Path
    study_world: Path
    checkpoint: Path
    converter: Path
    evaluation: Path
    package: Path
    responses: Path
    report_dir: Path
    timings_s: dict[str, float] = field(default_factory=dict)
    simulation: dict[str, Any] = field(default_factory=dict)
    checks: list[dict[str, Any]] = field(default_factory=list)
    demo_report: Path | None = None


# ------------------------------------------------------------------------------------------
# Reusing what is up to date


class StepCache:
    """Stamps of finished steps: ``{step: sha256 of its inputs}`` in ``out/demo_state.json``."""

    def __init__(self, out: Path) -> None:
        self.path = out / STATE_FILE
        self.state: dict[str, str] = json.loads(self.path.read_text()) if self.path.is_file() else {}

    @staticmethod
    def stamp(*parts: Any) -> str:
        blob = json.dumps(parts, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()

    def fresh(self, step: str, stamp: str, *outputs: Path) -> bool:
        return self.state.get(step) == stamp and all(p.exists() for p in outputs)

    def done(self, step: str, stamp: str) -> None:
        self.state[step] = stamp
        atomic_write_text(self.path, json.dumps(self.state, indent=2))


def _timed(timings: dict[str, float], name: str, fn: Callable[[], Any]) -> Any:
    t0 = time.perf_counter()
    value = fn()
    timings[name] = round(time.perf_counter() - t0, 1)
    return value


# ------------------------------------------------------------------------------------------
# Steps 1-3: data, models, evaluation


def make_worlds(cfg: DemoConfig, cache: StepCache) -> tuple[Path, Path]:
    """Training world (``train_clips`` clips) and a separate study world (other seed)."""
    from b2f.synth import generate_world

    world, study_world = cfg.out / "world", cfg.out / "study_world"
    n_study = 2 * cfg.study_clips + 6
    for path, n, seed, secs, name in ((world, cfg.train_clips, cfg.seed, cfg.clip_seconds, "world"),
                                      (study_world, n_study, cfg.seed + 1000, 8.0, "study_world")):
        stamp = cache.stamp(name, n, seed, secs)
        if cache.fresh(name, stamp, path / "world.json"):
            log.info("%s: up to date (%s)", name, path)
            continue
        generate_world(path, n_clips=n, seed=seed, duration_s=secs, overwrite=True)
        cache.done(name, stamp)
    return world, study_world


def train_models(cfg: DemoConfig, cache: StepCache, world: Path) -> tuple[Path, Path]:
    """A ``tiny`` B2F and a FLAME->ARKit converter trained on the training world."""
    from b2f.arkit.train import TrainSettings
    from b2f.arkit.train import run as train_arkit
    from b2f.train import TrainConfig, train

    world_stamp = cache.state.get("world", "")
    run_dir = cfg.out / "runs" / "b2f_tiny"
    ckpt = run_dir / "final.pt"
    stamp = cache.stamp("b2f", world_stamp, cfg.train_steps, cfg.train_batch, cfg.seed)
    if not cache.fresh("b2f", stamp, ckpt):
        if run_dir.exists():
            shutil.rmtree(run_dir)
        ckpt = Path(train(TrainConfig(data=world, out=run_dir, preset="tiny", steps=cfg.train_steps,
                                      seed=cfg.seed, ckpt_every=max(cfg.train_steps, 1), holdout=0.1,
                                      overrides={"batch_size": cfg.train_batch})))
        cache.done("b2f", stamp)
    converter = cfg.out / "runs" / "arkit.ckpt"
    stamp = cache.stamp("arkit", world_stamp, cfg.arkit_steps, cfg.seed)
    if not cache.fresh("arkit", stamp, converter):
        train_arkit(converter, data=world, settings=TrainSettings(steps=cfg.arkit_steps, seed=cfg.seed))
        cache.done("arkit", stamp)
    return ckpt, converter


def evaluate_model(cfg: DemoConfig, cache: StepCache, ckpt: Path, study_world: Path) -> Path:
    """The aligned / deranged / static table on the study world's clips (never trained on)."""
    from b2f.evaluate import evaluate, format_table, read_csv, write_csv

    out = cfg.out / "evaluation.csv"
    stamp = cache.stamp("evaluate", sha256_file(ckpt), cache.state.get("study_world", ""))
    if not cache.fresh("evaluate", stamp, out):
        write_csv(evaluate([ckpt], study_world, split="all", seed=cfg.seed), out)
        cache.done("evaluate", stamp)
    rows = read_csv(out)
    print("\nB2F on held-out synthetic clips (expression l2 error and std-dev difference; lower is better):")
    print(format_table(rows))
    return out


# ------------------------------------------------------------------------------------------
# Step 4: the study package


def _style_clip(study_world: Path, persona: str = "happy") -> Path:
    """A study-world clip with the given persona (else the last clip) as the style reference."""
    metas = sorted((study_world / "meta").rglob("*.json"))
    for meta_path in reversed(metas):
        meta = json.loads(meta_path.read_text())
        if str(meta.get("persona", {}).get("name", meta.get("persona"))).startswith(persona):
            rel = meta_path.relative_to(study_world / "meta").with_suffix(".npy")
            return study_world / "motion_data" / "smplx_322" / rel
    clips = sorted((study_world / "motion_data" / "smplx_322").rglob("*.npy"))
    return clips[-1]


def write_study_toml(cfg: DemoConfig, study_world: Path, ckpt: Path, converter: Path) -> Path:
    """The demo's study file: both paper experiments, step catch trials, small videos."""
    from render.config import RenderConfig

    clips_dir = study_world / "motion_data" / "smplx_322"
    style = _style_clip(study_world)
    rc = RenderConfig.for_size(cfg.render_size, cfg.render_size)
    render_table = "\n".join(f"{k} = {getattr(rc, k)}" for k in
                              ("width", "height", "inset_size", "inset_margin", "inset_border",
                               "label_size", "divider"))
    text = f"""# Written by `b2f demo`: the paper's two experiments on the demo's held-out synthetic clips.
[study]
id = "b2f-demo"
title = "Character animation study (demo)"
seed = {cfg.seed}

[model]
checkpoint = "{ckpt.resolve()}"
converter = "{converter.resolve()}"

[clips]
directory = "{clips_dir.resolve()}"
main = {cfg.study_clips}
duration_s = {cfg.stimulus_seconds}
offset_s = 0.5

[style]
clip = "{style.resolve()}"

[[experiments]]
preset = "static"

[[experiments]]
preset = "misaligned"
derangement_seed = 7

[catch]
clips = 2
hold_frames = 30

[presentation]
main_trials = {cfg.study_clips}
catch_trials = 2
seed = 1234

[platforms.prolific]
completion_code = "DEMO0OK"
failed_check_code = "DEMO0NO"

[render]
{render_table}
"""
    path = cfg.out / "study.toml"
    path.write_text(text)
    return path


def build_package(cfg: DemoConfig, study_toml: Path) -> Path:
    from study.builder import build_study

    package = cfg.out / "study"
    result = build_study(study_toml, package, workers=cfg.workers)
    log.info("study package: %d videos rendered, %d reused", result.rendered, result.reused)
    return package


# ------------------------------------------------------------------------------------------
# Step 5: the real server and simulated participants


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class RunningServer:
    """``b2f study serve`` in a subprocess, stopped on exit."""

    def __init__(self, package: Path, db_url: str, port: int, log_path: Path) -> None:
        self.url = f"http://127.0.0.1:{port}"
        self.log_path = log_path
        cmd = [sys.executable, "-m", "b2f.cli", "study", "serve", str(package), "--db", db_url,
               "--port", str(port), "--admin-secret", "demo-admin"]
        self._log = open(log_path, "w")  # noqa: SIM115 - closed in __exit__
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT)

    def __enter__(self) -> RunningServer:
        import requests

        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the study server exited early; see {self.log_path}")
            try:
                requests.get(self.url + "/", timeout=1)
                return self
            except requests.ConnectionError:
                time.sleep(0.3)
        raise RuntimeError(f"the study server did not start within 60 s; see {self.log_path}")

    def __exit__(self, *exc: object) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self._log.close()


def stimulus_index(package: Path) -> dict[str, dict[str, Any]]:
    """Video file name -> manifest stimulus (what a simulated participant 'sees' in a video)."""
    manifest = json.loads((package / "manifest.json").read_text())
    return {Path(s["file"]).name: s for s in manifest["stimuli"]}


def make_policy(kind: str, stimuli: dict[str, dict[str, Any]]) -> Callable:
    """A simulated participant's answers.

    ``mild``: prefers the side showing the aligned B2F face a little (catch trials: picks the
    animated side); ``catch_failer``: like ``mild`` but rates the step-motion side more natural.
    """
    def policy(trial: dict[str, Any], question: str, scale: list[str], rng: random.Random) -> str:
        stim = stimuli[Path(str(trial["video"]).split("?")[0]).name]
        method = stim["method_side"].lower()
        other = "b" if method == "a" else "a"
        if stim["kind"] != "main":
            favour = other if (kind == "catch_failer" and question == "naturalness") else method
            return f"strongly_{favour}" if rng.random() < 0.6 else f"slightly_{favour}"
        u = rng.random()
        if u < 0.22:
            return f"strongly_{method}"
        if u < 0.50:
            return f"slightly_{method}"
        if u < 0.80:
            return "no_difference"
        if u < 0.93:
            return f"slightly_{other}"
        return f"strongly_{other}"

    return policy


def simulate_participants(cfg: DemoConfig, package: Path) -> tuple[Path, dict[str, Any]]:
    """Run the simulated crowd through the real server; export ``responses.csv``."""
    from study.export import export_responses
    from study.simulate_client import SimulatedParticipant

    db_path = cfg.out / "demo_study.sqlite3"
    db_path.unlink(missing_ok=True)  # a fresh simulated crowd on every run
    db_url = f"sqlite:///{db_path.resolve()}"
    stimuli = stimulus_index(package)
    port = cfg.serve_port or free_port()
    n_exp = 2
    plan: list[tuple[str, dict[str, Any]]] = []
    for i in range(cfg.participants_per_experiment * n_exp):
        kind = "catch_failer" if i % cfg.participants_per_experiment < cfg.catch_failers_per_experiment else "mild"
        plan.append((kind, {}))
    plan.append(("quitter", {}))
    summary: dict[str, Any] = {"participants": 0, "completed": 0, "catch_failers": 0,
                               "quitters": 0, "duplicate_refused": False, "db_url": db_url,
                               "planted": {}}
    with RunningServer(package, db_url, port, cfg.out / "demo_server.log") as server:
        for i, (kind, _) in enumerate(plan):
            pid = f"demo{i:03d}"
            url = f"{server.url}/?PROLIFIC_PID={pid}&STUDY_ID=demo&SESSION_ID=sess{i:03d}"
            policy = make_policy("catch_failer" if kind == "catch_failer" else "mild", stimuli)
            participant = SimulatedParticipant(url, policy=policy, seed=cfg.seed * 1000 + i,
                                               stop_after=2 if kind == "quitter" else None)
            result = participant.run()
            summary["planted"][pid] = kind
            summary["participants"] += 1
            summary["completed"] += int(result.completed)
            summary["catch_failers"] += int(kind == "catch_failer")
            summary["quitters"] += int(kind == "quitter")
        # the same worker (demo000) tries again with a new session: the server must refuse
        again = SimulatedParticipant(f"{server.url}/?PROLIFIC_PID=demo000&STUDY_ID=demo&SESSION_ID=again",
                                     policy=make_policy("mild", stimuli), seed=99)
        try:
            again.run()
        except RuntimeError as exc:
            summary["duplicate_refused"] = True
            summary["duplicate_message"] = str(exc)[:200]
    responses = cfg.out / "responses.csv"
    export_responses(db_url, responses)
    return responses, summary


# ------------------------------------------------------------------------------------------
# Step 6: analysis


def analyze(cfg: DemoConfig, responses: Path) -> Path:
    from analysis.report import write_report

    out = cfg.out / "analysis"
    write_report(responses, out, seed=cfg.seed)
    return out


def planted_checks(sim: dict[str, Any], responses: Path, report_dir: Path) -> list[dict[str, Any]]:
    """Compare what the simulation planted with what the server and the analysis found.

    Planted workers are matched to exported participants through the server's salted worker
    hash (the same function the export uses), so nothing here trusts the analysis' own output.
    """
    import pandas as pd
    from sqlalchemy.orm import Session

    from study.export import worker_hash
    from study.server.db import make_engine, worker_hash_salt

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
    expect = {"mild": "retained", "catch_failer": "catch", "quitter": "incomplete"}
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
             "procedural avatar, a tiny B2F and a converter trained here).", "",
             "## Simulated participants: planted vs found", "",
             "| planted | n planted | n in export | outcome | expected | ok |", "|---|---:|---:|---|---|---|"]
    lines += [f"| {c['planted']} | {c['n_planted']} | {c['n_in_export']} | {c['outcome']} | {c['expected']} | "
              f"{'yes' if c['ok'] else '**NO**'} |" for c in checks]
    lines += ["", "Simulated preference: on main trials, 22 % strongly and 28 % slightly for the aligned "
              "face, 30 % no difference, 13 % slightly and 7 % strongly for the baseline "
              "(expected net preference +30 points).", "",
              "## Participant flow (analysis)", "", "| " + " | ".join(flow.columns) + " |",
              "|" + "---|" * len(flow.columns)]
    lines += ["| " + " | ".join(str(v).removesuffix(".0") for v in row) + " |" for row in flow.itertuples(index=False)]
    lines += ["", "## Net preference for the aligned face (retained participants)", "",
              "| experiment | question | answers | participants | net (95 % CI) | Wilcoxon p (Holm) |", "|---|---|---:|---:|---|---|"]
    for r in stats.itertuples(index=False):
        lines.append(f"| {r.experiment} | {r.question} | {r.n_answers} | {r.n_participants} | "
                     f"{r.net:+.1f} ({r.net_ci_low:+.1f}, {r.net_ci_high:+.1f}) | {r.wilcoxon_p_holm:.3g} |")
    ev = pd.read_csv(res.evaluation)
    lines += ["", "## The model on held-out clips (`b2f evaluate`)", "",
              "| " + " | ".join(ev.columns) + " |", "|" + "---|" * len(ev.columns)]
    lines += ["| " + " | ".join(f"{v:.4f}" if isinstance(v, float) else str(v) for v in row) + " |"
              for row in ev.itertuples(index=False)]
    lines += ["", f"Full analysis report: [{res.report_dir / 'report.html'}]({res.report_dir / 'report.html'})",
              f"Contact sheet: {res.package / 'contact_sheet.png'}", ""]
    out = res.out / "demo_report.md"
    out.write_text("\n".join(lines))
    return out


# ------------------------------------------------------------------------------------------


def run_demo(cfg: DemoConfig) -> DemoResult:
    """Run every step (skipping the ones that are up to date) and return the paths."""
    cfg.out.mkdir(parents=True, exist_ok=True)
    cache = StepCache(cfg.out)
    t: dict[str, float] = {}
    world, study_world = _timed(t, "1 synthetic data", lambda: make_worlds(cfg, cache))
    ckpt, converter = _timed(t, "2 training", lambda: train_models(cfg, cache, world))
    evaluation = _timed(t, "3 evaluation", lambda: evaluate_model(cfg, cache, ckpt, study_world))
    toml = write_study_toml(cfg, study_world, ckpt, converter)
    package = _timed(t, "4 study build", lambda: build_package(cfg, toml))
    responses, sim = _timed(t, "5 simulated participants", lambda: simulate_participants(cfg, package))
    report_dir = _timed(t, "6 analysis", lambda: analyze(cfg, responses))
    res = DemoResult(cfg.out, world, study_world, ckpt, converter, evaluation, package, responses,
                     report_dir, t, sim)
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


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="b2f demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder (default demo_out)")
    defaults = DemoConfig(out=Path("."))
    for name, value in asdict(defaults).items():
        if name == "out":
            continue
        p.add_argument("--" + name.replace("_", "-"), type=type(value), default=value)
    args = p.parse_args(argv)
    cfg = DemoConfig(**{k: v for k, v in vars(args).items()})
    t0 = time.perf_counter()
    res = run_demo(cfg)
    res.timings_s["total"] = round(time.perf_counter() - t0, 1)
    print_summary(res)
    return 0 if all(c["ok"] for c in res.checks) else 1
