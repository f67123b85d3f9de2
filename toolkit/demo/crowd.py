"""Step 5 of the demo: the real HIT server and simulated participants answering through it."""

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
    from study.server.export import export_responses
    from study.server.simulate_client import SimulatedParticipant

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
