"""A simulated participant over HTTP: enters through a study URL and answers through the same JSON
API the page uses (docs/participant_api.md). Used by the demo, the load benchmark and the tests.

Example
-------
>>> from study.simulate.http_participant import SimulatedParticipant
>>> from study.simulate.policies import always
>>> p = SimulatedParticipant("http://127.0.0.1:5000/?local=sim-1", policy=always("slightly_a"))
>>> result = p.run()          # doctest: +SKIP
>>> result.completion_code    # doctest: +SKIP
"""

from __future__ import annotations

import random
import secrets
import time
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urljoin, urlsplit

import requests

from study.simulate.policies import Policy, uniform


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
