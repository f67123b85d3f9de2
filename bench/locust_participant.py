"""Locust scenario of one study participant (``bench/bench_load.py`` runs it; not a test).

Each simulated participant does what the participant's page does, paced like a person: entry,
device check, consent, the practice video, then every trial -- the video fetched with an HTTP
Range request, the video's duration, 1.5 s of thought per question -- and ``complete``. With
``B2F_FLOW=page`` (the default: what ``static/study.js`` sends) the csrf token and the state come
in the pages themselves, the practice's events go with ``start``, and a trial is
one request: its answers with its ``play`` and ``ended`` events. ``B2F_FLOW=old`` is the page
before that, the anchor: ``GET state`` after each page, ``play`` and ``ended`` sent as they happen,
one request per answer. Every think time is divided by ``B2F_PACE`` (1 = real pace). Every ``B2F_RESEND_EVERY``-th answer request
is sent twice (the second must be a duplicate). A connection error or a 5xx is resent with the
same body after a short wait, as the page's queue does. Each acknowledged answer is appended to
``B2F_ACK_FILE`` (JSON lines) for the lost/duplicated check. When ``B2F_USERS`` participants have
finished, locust stops by itself.

    B2F_PACE=10 B2F_USERS=200 B2F_ACK_FILE=acks.jsonl \\
        locust -f bench/locust_participant.py --headless -u 200 -r 200 -H http://127.0.0.1:PORT
"""

from __future__ import annotations

import html
import json
import os
import re
import secrets

import gevent
from locust import FastHttpUser, events, task
from locust.exception import StopUser

PACE = float(os.environ.get("B2F_PACE", "1"))
USERS = int(os.environ.get("B2F_USERS", "200"))
RESEND_EVERY = int(os.environ.get("B2F_RESEND_EVERY", "5"))
ACK_FILE = os.environ.get("B2F_ACK_FILE", "")
FLOW = os.environ.get("B2F_FLOW", "page")
ENTRY_PREFIX = os.environ.get("B2F_ENTRY_PREFIX", "load")  # the local ids: ENTRY_PREFIX-<random>
#: resends of a request that met a connection error or a 5xx (an instance going down)
RESENDS = 6
#: seconds a person takes per question (the issue's paced probe)
ANSWER_THINK_S = 1.5
VIEWPORT = (1600, 1000)
_CSRF = re.compile(r'data-csrf="([^"]+)"')
_STATE = re.compile(r'<script type="application/json" id="b2f-state">(.*?)</script>', re.S)
_finished = {"n": 0}


@events.test_start.add_listener
def _reset(**_kw) -> None:  # noqa: ANN003 - locust's event arguments
    _finished["n"] = 0


class Participant(FastHttpUser):
    """One participant from entry to completion, then it stops."""

    def think(self, seconds: float) -> None:
        gevent.sleep(seconds / PACE)

    def expect(self, method: str, path: str, name: str, codes: tuple[int, ...], **kw):  # noqa: ANN003, ANN201
        """One request; a connection error (status 0: e.g. the server closed an idle keep-alive
        connection just as it was reused) or a 5xx (an app instance going down behind nginx) is
        resent with the same body, as the page's queue does, and counted under ``retry``; anything
        else unexpected fails."""
        for attempt in range(RESENDS + 1):
            with self.client.request(method, path, name=name if attempt == 0 else "retry (connection error)",
                                     catch_response=True, allow_redirects=False, **kw) as resp:
                if (resp.status_code == 0 or resp.status_code >= 500) and attempt < RESENDS:
                    resp.success()  # counted by its own name; the resend below is the real request
                    gevent.sleep(0.2 * (attempt + 1))
                    continue
                if resp.status_code not in codes:
                    resp.failure(f"{name}: HTTP {resp.status_code} {str(resp.text)[:120]}")
                    raise StopUser()
                resp.success()
                return resp
        raise StopUser()

    def api(self, path: str, body: dict, codes: tuple[int, ...] = (200,)):  # noqa: ANN201
        resp = self.expect("POST", f"{self.base}/{path}", f"POST {path}", codes, json=body,
                           headers={"X-CSRF-Token": self.csrf})
        return resp.json()

    def page(self, name: str) -> str:
        return self.expect("GET", f"/s/{self.token}/{name}", "GET page", (200,)).text

    def page_state(self, name: str) -> dict:
        """A page that carries the participant's state (instructions, trials)."""
        return json.loads(_STATE.search(self.page(name))[1])

    def viewing(self, trial: int, spec: dict) -> list[dict]:
        """Watch the trial's video; its ``play`` and ``ended`` events, to be sent with the answers."""
        self.expect("GET", spec["video"], "GET media (range)", (206, 200), headers={"Range": "bytes=0-"})
        self.think(spec["duration_s"])
        ms = int(spec["duration_s"] * 1000) + 20
        return [{"trial": trial, "type": "play", "key": secrets.token_hex(12), "data": {"n": 1}},
                {"trial": trial, "type": "ended", "key": secrets.token_hex(12),
                 "data": {"covered": 1.0, "wall_ms": ms, "n": 1}}]

    def watch(self, trial: int, spec: dict) -> None:
        self.expect("GET", spec["video"], "GET media (range)", (206, 200), headers={"Range": "bytes=0-"})
        self.api("events", {"trial": trial, "type": "play", "key": secrets.token_hex(12), "data": {"n": 1}})
        self.think(spec["duration_s"])
        ms = int(spec["duration_s"] * 1000) + 20
        reply = self.api("events", {"trial": trial, "type": "ended", "key": secrets.token_hex(12),
                                    "data": {"covered": 1.0, "wall_ms": ms, "n": 1}})
        if trial and not reply["full_view"]:
            raise RuntimeError(f"trial {trial}: the full viewing was not accepted")

    @task
    def take_part(self) -> None:
        self.acked: list[list] = []
        try:
            self._take_part()
        finally:  # finished or gave up: locust quits once every participant has
            if ACK_FILE and self.acked:
                with open(ACK_FILE, "a", encoding="utf-8") as fh:
                    fh.write("".join(json.dumps(a) + "\n" for a in self.acked))
            _finished["n"] += 1
            if _finished["n"] >= USERS:
                gevent.spawn_later(0.5, self.environment.runner.quit)
        raise StopUser()

    def _take_part(self) -> None:
        resp = self.expect("GET", f"/?local={ENTRY_PREFIX}-{secrets.token_hex(8)}", "GET entry", (302,))
        self.token = resp.headers["Location"].split("/")[2]
        self.base = f"/api/s/{self.token}"
        if FLOW == "old":
            return self._take_part_old()
        self.csrf = html.unescape(_CSRF.search(self.page("device"))[1])
        self.api("device", {"width": VIEWPORT[0], "height": VIEWPORT[1], "mobile": False, "touch": False})
        self.page("consent")
        self.think(5.0)  # reading the consent form
        self.api("consent", {"agree": True})
        state = self.page_state("instructions")
        self.think(5.0)  # reading the instructions
        events = self.viewing(0, state["practice"])
        self.think(ANSWER_THINK_S * len(state["questions"]))
        self.api("start", {"events": [*events, {"trial": 0, "type": "practice", "key": secrets.token_hex(12),
                                                "data": {}}]})
        state = self.page_state("trials")
        for n, spec in enumerate(state["trials"], 1):
            events = self.viewing(spec["trial"], spec)
            self.think(ANSWER_THINK_S * len(state["questions"]))
            body = {"answers": [{"trial": spec["trial"], "question": q["id"], "response": "slightly_a",
                                 "rt_ms": 1500, "key": secrets.token_hex(12)} for q in state["questions"]],
                    "events": events}
            reply = self.api("answers", body, (201,))
            if not reply["events"][-1]["full_view"]:
                raise RuntimeError(f"trial {spec['trial']}: the full viewing was not accepted")
            self.acked += [[self.token, a["trial"], a["question"], a["response"]] for a in body["answers"]]
            if RESEND_EVERY and n % RESEND_EVERY == 0 and not self.api("answers", body, (200,))["duplicate"]:
                raise RuntimeError("a resent answer was not recognised as a duplicate")
        self.api("complete", {})
        self.page("complete")

    def _take_part_old(self) -> None:
        """The page before one request per trial (the anchor of ``bench/bench_load.py``)."""
        self.page("device")
        state = self.expect("GET", f"{self.base}/state", "GET state", (200,)).json()
        self.csrf = state["csrf_token"]
        self.api("device", {"width": VIEWPORT[0], "height": VIEWPORT[1], "mobile": False, "touch": False})
        self.page("consent")
        self.think(5.0)  # reading the consent form
        self.api("consent", {"agree": True})
        self.page("instructions")
        self.expect("GET", f"{self.base}/state", "GET state", (200,))
        self.think(5.0)  # reading the instructions
        self.watch(0, state["practice"])
        self.think(ANSWER_THINK_S * len(state["questions"]))
        self.api("events", {"trial": 0, "type": "practice", "key": secrets.token_hex(12), "data": {}})
        self.api("start", {})
        self.page("trials")
        state = self.expect("GET", f"{self.base}/state", "GET state", (200,)).json()
        n = 0
        for spec in state["trials"]:
            self.watch(spec["trial"], spec)
            self.think(ANSWER_THINK_S * len(state["questions"]))
            items = [{"trial": spec["trial"], "question": q["id"], "response": "slightly_a",
                      "rt_ms": 1500, "key": secrets.token_hex(12)} for q in state["questions"]]
            for body in items:  # one request per answer
                self.api("answers", body, (201,))
                self.acked.append([self.token, body["trial"], body["question"], body["response"]])
                n += 1
                if RESEND_EVERY and n % RESEND_EVERY == 0 and not self.api("answers", body, (200,))["duplicate"]:
                    raise RuntimeError("a resent answer was not recognised as a duplicate")
        self.api("complete", {})
        self.page("complete")
