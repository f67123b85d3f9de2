"""A simulated participant: enters through a study URL and answers through the same JSON API the
page uses (docs/participant_api.md). Used by the demo, the load benchmark and the tests.

Policies: :func:`always`, :func:`uniform` (and the demo's planted ``mild`` / ``catch_failer``,
``toolkit.demo.crowd``) answer regardless of the videos, for testing the analysis; :func:`observer`
is a **model observer** whose answers are caused by the stimuli: an ordinal-logistic
psychometric function of the stimulus audit's between-side differences (``docs/audit.md``).

Example
-------
>>> from study.server.simulate_client import SimulatedParticipant, always
>>> p = SimulatedParticipant("http://127.0.0.1:5000/?local=sim-1", policy=always("slightly_a"))
>>> result = p.run()          # doctest: +SKIP
>>> result.completion_code    # doctest: +SKIP
"""

from __future__ import annotations

import csv
import math
import random
import secrets
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urljoin, urlsplit

import requests

#: policy(trial, question, scale_values, rng) -> response value
Policy = Callable[[dict[str, Any], str, list[str], random.Random], str]


def always(value: str) -> Policy:
    """A policy that gives the same answer every time."""
    return lambda trial, question, scale, rng: value


def uniform(trial: dict[str, Any], question: str, scale: list[str], rng: random.Random) -> str:
    """A policy that answers uniformly at random."""
    return rng.choice(scale)


#: per-question weights ``(motion, coupling)`` of the observer's evidence; other questions: DEFAULT
OBSERVER_WEIGHTS: dict[str, tuple[float, float]] = {
    "naturalness": (1.0, 1.5),
    "engagement": (1.2, 1.0),
    "expressiveness": (1.5, 0.8),
}
DEFAULT_OBSERVER_WEIGHT: tuple[float, float] = (1.0, 1.0)
#: latent cut points, strongly_b | slightly_b | no_difference | slightly_a | strongly_a (the same
#: as the analysis' simulation, analysis.simulate.THRESHOLDS)
OBSERVER_THRESHOLDS: tuple[float, float, float, float] = (-2.5, -0.8, 0.8, 2.5)


@dataclass(frozen=True)
class ObserverSettings:
    """The model observer's parameters (``docs/audit.md``, "The model observer").

    noise : scale of the logistic decision noise (1 = the analysis' ordinal model; larger = a
        less reliable observer, weaker preferences).
    bias_sd : SD of each participant's position bias towards side A (latent units).
    lapse_max : each participant's lapse rate is drawn uniformly from ``[0, lapse_max]``; a lapse
        is a uniformly random answer.
    detection_std : face motion (ARKit std) at which a face is half visible.
    coupling_scale : a coupling difference of this size is one latent unit.
    jerk_weight : weight of the log step-jerk ratio on catch trials.
    weights : question -> (motion weight, coupling weight).
    """

    noise: float = 1.0
    bias_sd: float = 0.3
    lapse_max: float = 0.1
    detection_std: float = 0.01
    coupling_scale: float = 0.1
    jerk_weight: float = 1.0
    weights: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(OBSERVER_WEIGHTS))


def read_audit(package: str | Path) -> dict[str, dict[str, Any]]:
    """``pair -> audit row`` of ``PKG/audit/audit.csv`` (numbers as float, flags as bool)."""
    path = Path(package) / "audit" / "audit.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found; run b2f study audit {package} first")
    out: dict[str, dict[str, Any]] = {}
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            rec: dict[str, Any] = {}
            for k, v in row.items():
                if v in ("true", "false"):
                    rec[k] = v == "true"
                else:
                    try:
                        rec[k] = float(v) if v != "" else math.nan
                    except ValueError:
                        rec[k] = v
            for k in ("pair", "experiment", "kind", "clip", "method", "baseline", "flags"):
                rec[k] = row.get(k, "")
            out[row["pair"]] = rec
    return out


def _finite(v: Any, default: float = 0.0) -> float:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else default


def observer_evidence(row: Mapping[str, Any], question: str, settings: ObserverSettings) -> float:
    """The latent preference for the method side of one pair and question (before noise).

    ``motion = ln((s_m + d) / (s_b + d))`` with ``s`` the sides' face std and ``d`` the
    detection std (a Weber contrast of visible face motion); ``visible = min(v_m, v_b)`` with
    ``v = s / (s + d)``; ``coupling = visible * (c_m - c_b) / coupling_scale``; on catch pairs
    ``jerk = ln(jerk_ratio)`` (the step side's jerk gives it away). The evidence is
    ``w_motion * motion + w_coupling * coupling + jerk_weight * jerk``.
    """
    d = settings.detection_std
    s_m, s_b = _finite(row.get("face_std_method")), _finite(row.get("face_std_baseline"))
    motion = math.log((s_m + d) / (s_b + d))
    visible = min(s_m / (s_m + d), s_b / (s_b + d))
    coupling = visible * _finite(row.get("coupling_difference")) / settings.coupling_scale
    w_motion, w_coupling = settings.weights.get(question, DEFAULT_OBSERVER_WEIGHT)
    evidence = w_motion * motion + w_coupling * coupling
    ratio = _finite(row.get("jerk_ratio"), 1.0)
    if row.get("baseline") == "step" and ratio > 0:
        evidence += settings.jerk_weight * math.log(ratio)
    return evidence


def observer_answer(evidence: float, method_side: str, bias: float, lapse: float, noise: float,
                    scale: list[str], rng: random.Random) -> str:
    """One ordinal-logistic answer: latent ``x * evidence + bias + noise * logistic`` (``x`` = +1
    with the method on A) cut at :data:`OBSERVER_THRESHOLDS`; a lapse answers at random."""
    if rng.random() < lapse:
        return rng.choice(scale)
    u = min(max(rng.random(), 1e-12), 1 - 1e-12)
    x = 1.0 if method_side == "A" else -1.0
    latent = x * evidence + bias + noise * math.log(u / (1 - u))
    level = sum(latent > t for t in OBSERVER_THRESHOLDS)  # 0 = strongly_b .. 4 = strongly_a
    return ("strongly_b", "slightly_b", "no_difference", "slightly_a", "strongly_a")[level]


def observer(audit: Mapping[str, Mapping[str, Any]], stimuli: Mapping[str, Mapping[str, Any]],
             settings: ObserverSettings | None = None, *, seed: int | None = None) -> Policy:
    """A model observer (one participant): answers from the stimulus audit, not from a plant.

    Parameters
    ----------
    audit : ``pair -> audit row`` (:func:`read_audit`).
    stimuli : video file name -> manifest stimulus (``pair``, ``kind``, ``method_side``,
        optional ``expected``).
    settings : :class:`ObserverSettings`.
    seed : draws this participant's position bias and lapse rate.

    The returned policy's ``bias`` and ``lapse`` attributes hold the participant's draws.
    Instructed catches are answered as instructed (unless the participant lapses).
    """
    cfg = settings or ObserverSettings()
    draw = random.Random(seed)
    bias = draw.gauss(0.0, cfg.bias_sd) if cfg.bias_sd > 0 else 0.0
    lapse = draw.uniform(0.0, cfg.lapse_max)

    def policy(trial: dict[str, Any], question: str, scale: list[str], rng: random.Random) -> str:
        stim = stimuli[Path(str(trial["video"]).split("?")[0]).name]
        expected = stim.get("expected") or {}
        if stim.get("kind") == "instructed" and question in expected:
            return expected[question] if rng.random() >= lapse else rng.choice(scale)
        row = audit.get(stim["pair"])
        if row is None:
            raise KeyError(f"pair {stim['pair']!r} is not in the audit; rerun b2f study audit")
        evidence = observer_evidence(row, question, cfg)
        return observer_answer(evidence, stim["method_side"], bias, lapse, cfg.noise, scale, rng)

    policy.bias, policy.lapse = bias, lapse  # type: ignore[attr-defined]
    return policy


@dataclass
class Result:
    participant_url: str  # /s/<token>/ (opaque)
    answers: dict[tuple[int, str], str] = field(default_factory=dict)  # acknowledged answers
    latencies_s: list[float] = field(default_factory=list)  # every API request's round trip
    completed: bool = False
    final_url: str | None = None  # where completion sends the participant
    completion_code: str | None = None


class SimulatedParticipant:
    """One participant driven over HTTP.

    Parameters
    ----------
    entry_url : the full entry URL (MTurk-, Prolific- or local-style query string).
    policy : ``policy(trial, question, scale, rng) -> response``; ``trial`` is the API's trial dict
        (``trial`` position, ``video``, ``duration_s``, ...).
    watch : sleep for each video's duration between ``play`` and ``ended`` (needed when the server
        runs with ``STRICT_VIEW_TIMING``); otherwise report a full viewing at once.
    retries : per request, on connection errors and 5xx (the same idempotency key is resent).
    duplicate_every : resend every n-th answer once more (exercises idempotency); 0 = never.
    stop_after : answer only this many trials, then return (``completed`` False).
    """

    def __init__(self, entry_url: str, policy: Policy = uniform, *, seed: int | None = None,
                 watch: bool = False, retries: int = 50, retry_wait_s: float = 0.2,
                 duplicate_every: int = 0, stop_after: int | None = None, timeout_s: float = 30.0,
                 session: requests.Session | None = None) -> None:
        self.entry_url = entry_url
        self.policy = policy
        self.rng = random.Random(seed)
        self.watch = watch
        self.retries = retries
        self.retry_wait_s = retry_wait_s
        self.duplicate_every = duplicate_every
        self.stop_after = stop_after
        self.timeout_s = timeout_s
        self.http = session or requests.Session()
        self.http.headers.setdefault("User-Agent", "b2f-simulated-participant/1 (X11; Linux x86_64)")
        self.api = ""
        self.csrf = ""
        self.result: Result | None = None

    # -- HTTP with retries ------------------------------------------------------------------------
    def _request(self, method: str, url: str, **kw: Any) -> requests.Response:
        last: Exception | None = None
        for _ in range(self.retries + 1):
            t0 = time.perf_counter()
            try:
                resp = self.http.request(method, url, timeout=self.timeout_s, **kw)
            except (requests.ConnectionError, requests.Timeout,
                    requests.exceptions.ChunkedEncodingError) as exc:
                last = exc
            else:
                if self.result is not None:
                    self.result.latencies_s.append(time.perf_counter() - t0)
                if resp.status_code < 500:
                    return resp
                last = RuntimeError(f"{method} {url}: HTTP {resp.status_code}")
            time.sleep(self.retry_wait_s)
        raise RuntimeError(f"{method} {url} failed after {self.retries} retries: {last}")

    def post(self, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        """POST to the participant API; raises ``RuntimeError`` naming the server's refusal."""
        resp = self._request("POST", f"{self.api}/{path}", json=body or {},
                             headers={"X-CSRF-Token": self.csrf})
        data = resp.json()
        if resp.status_code >= 400:
            raise RuntimeError(f"{path}: {resp.status_code} {data.get('error')}: {data.get('message')}")
        return data

    def state(self) -> dict[str, Any]:
        resp = self._request("GET", f"{self.api}/state")
        resp.raise_for_status()
        return resp.json()

    # -- the participant's path -------------------------------------------------------------------
    def enter(self) -> dict[str, Any]:
        """Open the entry URL, follow it to ``/s/<token>/...`` and read the state."""
        resp = self._request("GET", self.entry_url, allow_redirects=True)
        if resp.status_code >= 400:
            raise RuntimeError(f"entry refused: HTTP {resp.status_code}: {resp.text[:300]}")
        path = urlsplit(resp.url).path
        if not path.startswith("/s/"):
            raise RuntimeError(f"entry did not lead to a session page: {resp.url}")
        token = path.split("/")[2]
        self.api = urljoin(resp.url, f"/api/s/{token}")
        self.result = Result(participant_url=urljoin(resp.url, f"/s/{token}/"))
        state = self.state()
        self.csrf = state["csrf_token"]
        return state

    def _view(self, trial: int, duration_s: float) -> None:
        self.post("events", {"trial": trial, "type": "play", "key": secrets.token_hex(12), "data": {"n": 1}})
        if self.watch:
            time.sleep(duration_s)
        self.post("events", {"trial": trial, "type": "ended", "key": secrets.token_hex(12),
                             "data": {"covered": 1.0, "wall_ms": int(duration_s * 1000) + 10}})

    def run(self) -> Result:
        """Enter, pass the device check, consent, practice, answer every trial, complete."""
        state = self.enter()
        assert self.result is not None
        status = state["status"]
        if status == "allocated":
            w, h = state["min_viewport"]
            self.post("device", {"width": w + 200, "height": h + 200})
            status = "checked"
        if status == "checked":
            self.post("consent", {"agree": True})
            status = "consented"
        if status == "consented":
            self._view(0, state["practice"]["duration_s"])
            self.post("start")
        state = self.state()
        scale = [s["value"] for s in state["scale"]]
        n_answered = 0
        for trial in state["trials"]:
            pos = trial["trial"]
            held = state["answered"].get(str(pos), {})
            todo = [q["id"] for q in state["questions"] if q["id"] not in held]
            for q, r in held.items():
                self.result.answers[(pos, q)] = r
            if not todo:
                continue
            if self.stop_after is not None and n_answered >= self.stop_after:
                return self.result
            self._view(pos, trial["duration_s"])
            for q in todo:
                response = self.policy(trial, q, scale, self.rng)
                body = {"trial": pos, "question": q, "response": response,
                        "rt_ms": self.rng.randint(300, 4000), "key": secrets.token_hex(12)}
                self.post("answers", body)
                self.result.answers[(pos, q)] = response
                if self.duplicate_every and len(self.result.answers) % self.duplicate_every == 0:
                    dup = self.post("answers", body)
                    if not dup["duplicate"]:
                        raise RuntimeError("a resent answer was stored twice")
            n_answered += 1
        done = self.post("complete")
        self.result.completed = True
        page = self._request("GET", urljoin(self.api, done["next"]), allow_redirects=False)
        self.result.final_url = page.headers.get("Location") or page.url
        marker = 'id="completion-code">'
        if marker in page.text:
            self.result.completion_code = page.text.split(marker, 1)[1].split("<", 1)[0]
        elif 'name="completion_code" value="' in page.text:
            self.result.completion_code = page.text.split('name="completion_code" value="', 1)[1].split('"', 1)[0]
        return self.result
