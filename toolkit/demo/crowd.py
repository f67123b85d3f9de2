"""Step 5 of the demo: the real HIT server and simulated participants answering through it.

The retained participants are model observers (``study.simulate.observer.observer``): their
answers follow the stimulus audit's between-side differences, so the demo's result comes from the
stimuli, not from a planted preference. They are not people."""

from __future__ import annotations

import json
import random
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from toolkit.demo.config import DemoConfig


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class RunningServer:
    """``b2f study serve`` in a subprocess, stopped on exit."""

    def __init__(self, package: Path, db_url: str, port: int, log_path: Path) -> None:
        self.url = f"http://127.0.0.1:{port}"
        self.log_path = log_path
        cmd = [sys.executable, "-m", "toolkit.cli", "study", "serve", str(package), "--db", db_url,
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


def make_policy(kind: str, stimuli: dict[str, dict[str, Any]], *, audit: dict[str, dict[str, Any]] | None = None,
                seed: int | None = None) -> Callable:
    """A simulated participant's answers.

    ``observer``: the **model observer** of ``study.simulate.observer.observer`` (answers
    caused by the stimuli, through the package's audit ``audit``; ``seed`` draws its position bias
    and lapse rate). Planted policies that ignore the videos, for testing the analysis:
    ``mild`` prefers the side showing the aligned B2F face a little (catch trials: picks the
    animated side); ``catch_failer`` is like ``mild`` but rates the step-motion side more natural.
    """
    if kind == "observer":
        from study.simulate.observer import observer

        if audit is None:
            raise ValueError("the observer policy needs the package's audit (b2f study audit)")
        return observer(audit, stimuli, seed=seed)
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


def _recording_catch_failures(policy: Callable, stimuli: dict[str, dict[str, Any]], failed: list[str]) -> Callable:
    """``policy``, noting in ``failed`` each catch trial where it rated the step side more natural
    (what the analysis' ``catch`` rule excludes), as the simulation's own record."""
    def recorded(trial: dict[str, Any], question: str, scale: list[str], rng: random.Random) -> str:
        answer = policy(trial, question, scale, rng)
        stim = stimuli[Path(str(trial["video"]).split("?")[0]).name]
        step_side = "b" if stim["method_side"] == "A" else "a"
        if stim["kind"] == "catch" and question == "naturalness" and answer.endswith(f"_{step_side}"):
            failed.append(stim["pair"])
        return answer

    return recorded


def simulate_participants(cfg: DemoConfig, package: Path) -> tuple[Path, dict[str, Any]]:
    """Run the simulated crowd through the real server; export ``responses.csv``."""
    from study.server.export import export_responses
    from study.simulate.http_participant import SimulatedParticipant
    from study.simulate.observer import read_audit

    db_path = cfg.out / "demo_study.sqlite3"
    db_path.unlink(missing_ok=True)  # a fresh simulated crowd on every run
    db_url = f"sqlite:///{db_path.resolve()}"
    stimuli = stimulus_index(package)
    audit = read_audit(package)  # the observer answers from the stimulus audit
    port = cfg.serve_port or free_port()
    n_exp = len(json.loads((package / "manifest.json").read_text())["experiments"])
    plan: list[tuple[str, dict[str, Any]]] = []
    for i in range(cfg.participants_per_experiment * n_exp):
        kind = "catch_failer" if i % cfg.participants_per_experiment < cfg.catch_failers_per_experiment else "observer"
        plan.append((kind, {}))
    plan.append(("quitter", {}))
    summary: dict[str, Any] = {"participants": 0, "completed": 0, "catch_failers": 0,
                               "quitters": 0, "duplicate_refused": False, "db_url": db_url,
                               "planted": {}}
    with RunningServer(package, db_url, port, cfg.out / "demo_server.log") as server:
        for i, (kind, _) in enumerate(plan):
            pid = f"demo{i:03d}"
            url = f"{server.url}/?PROLIFIC_PID={pid}&STUDY_ID=demo&SESSION_ID=sess{i:03d}"
            policy = make_policy("catch_failer" if kind == "catch_failer" else "observer", stimuli, audit=audit,
                                 seed=cfg.seed * 1000 + i)
            failed: list[str] = []
            if kind == "observer":
                policy = _recording_catch_failures(policy, stimuli, failed)
            participant = SimulatedParticipant(url, policy=policy, seed=cfg.seed * 1000 + i,
                                               stop_after=2 if kind == "quitter" else None)
            result = participant.run()
            # a model observer can fail a catch by itself (a lapse, a weak step): its own record says so
            summary["planted"][pid] = "observer_failed_catch" if failed else kind
            summary["participants"] += 1
            summary["completed"] += int(result.completed)
            summary["catch_failers"] += int(kind == "catch_failer")
            summary["quitters"] += int(kind == "quitter")
        # the same worker (demo000) tries again with a new session: the server must refuse
        again = SimulatedParticipant(f"{server.url}/?PROLIFIC_PID=demo000&STUDY_ID=demo&SESSION_ID=again",
                                     policy=make_policy("observer", stimuli, audit=audit, seed=99), seed=99)
        try:
            again.run()
        except RuntimeError as exc:
            summary["duplicate_refused"] = True
            summary["duplicate_message"] = str(exc)[:200]
    responses = cfg.out / "responses.csv"
    export_responses(db_url, responses)
    return responses, summary
