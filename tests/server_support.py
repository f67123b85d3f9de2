"""Helpers shared by the ``test_server_*`` files (fixtures are in ``server_fixtures.py``)."""

from __future__ import annotations

import secrets
from collections.abc import Callable
from pathlib import Path
from typing import Any

SUBMIT_HOST = "http://127.0.0.1:9"  # a turkSubmitTo stand-in host allowed in tests
MTURK_QS = {"hitId": "HIT1", "assignmentId": "ASG1", "workerId": "WORKER1",
            "turkSubmitTo": SUBMIT_HOST}


def make_config(package_dir: Path, db_url: str, tmp_path: Path, **overrides: Any) -> dict[str, Any]:
    return {"PACKAGE_DIR": str(package_dir), "DATABASE_URL": db_url, "SECRET_KEY": "test-secret",
            "ADMIN_SECRET": "admin-pw", "INSTANCE_PATH": str(tmp_path / "instance"),
            "TURK_SUBMIT_HOSTS": ["https://www.mturk.com", SUBMIT_HOST], **overrides}


def count(app, model) -> int:  # noqa: ANN001
    from sqlalchemy import func, select
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return s.scalar(select(func.count()).select_from(model))


class Walker:
    """Drives one participant through the Flask test client (the page's API calls)."""

    def __init__(self, client, query: dict[str, str] | None = None) -> None:  # noqa: ANN001
        self.client = client
        self.query = dict(MTURK_QS if query is None else query)
        self.token = ""
        self.csrf = ""
        self.state: dict[str, Any] = {}

    def enter(self):  # noqa: ANN201
        resp = self.client.get("/", query_string=self.query)
        assert resp.status_code == 302, resp.get_data(as_text=True)
        self.token = resp.headers["Location"].split("/")[2]
        self.refresh()
        return resp

    def refresh(self) -> dict[str, Any]:
        self.state = self.client.get(f"/api/s/{self.token}/state").get_json()
        self.csrf = self.state["csrf_token"]
        return self.state

    def post(self, path: str, body: dict[str, Any] | None = None, csrf: str | None = None):  # noqa: ANN201
        headers = {"X-CSRF-Token": self.csrf if csrf is None else csrf}
        return self.client.post(f"/api/s/{self.token}/{path}", json=body or {}, headers=headers)

    def to_trials(self) -> None:
        assert self.post("device", {"width": 1280, "height": 800}).status_code == 200
        assert self.post("consent", {"agree": True}).status_code == 200
        assert self.post("start").status_code == 200

    def view(self, trial: int, duration_s: float = 1.0) -> None:
        assert self.post("events", {"trial": trial, "type": "play", "key": secrets.token_hex(8)}).status_code == 200
        resp = self.post("events", {"trial": trial, "type": "ended", "key": secrets.token_hex(8),
                                    "data": {"covered": 1.0, "wall_ms": int(duration_s * 1000) + 5}})
        assert resp.status_code == 200 and resp.get_json()["full_view"], resp.get_json()

    def answer(self, trial: int, question: str, response: str, key: str | None = None, rt_ms: int = 900):  # noqa: ANN201
        return self.post("answers", {"trial": trial, "question": question, "response": response,
                                     "rt_ms": rt_ms, "key": key or secrets.token_hex(8)})

    def answer_all(self, response: str | Callable[[int], str] = "slightly_a", upto: int | None = None) -> None:
        """Answer every open trial (up to ``upto``) with ``response`` or ``response(trial)``."""
        questions = [q["id"] for q in self.state["questions"]]
        for t in self.state["trials"][:upto]:
            if set(self.state["answered"].get(str(t["trial"]), {})) == set(questions):
                continue  # already held
            self.view(t["trial"], t["duration_s"])
            for q in questions:
                value = response(t["trial"]) if callable(response) else response
                resp = self.answer(t["trial"], q, value)
                assert resp.status_code == 201, resp.get_json()


def started_walker(client, query: dict[str, str] | None = None) -> Walker:  # noqa: ANN001
    """A participant who entered, passed the device check, consented and started the trials."""
    w = Walker(client, query)
    w.enter()
    w.to_trials()
    return w


def plan_of(app, token: str) -> list[dict[str, Any]]:  # noqa: ANN001
    """The server-side plan of the participant of ``token`` (tests only: the API never shows it)."""
    from sqlalchemy.orm import Session

    from study.server.models import Participant
    from study.server.tokens import read_participant_token

    with app.app_context():
        pid = read_participant_token(token)
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return s.get(Participant, pid).plan


def passing_catches(app, token: str, main: str = "slightly_a") -> Callable[[int], str]:  # noqa: ANN001
    """A response function that answers ``main`` on main trials and passes every catch trial
    (strongly for the method's side: the step-motion side is never rated more natural, and the
    factory's instructed catch expects strongly_<method side>)."""
    plan = {t["position"]: t for t in plan_of(app, token)}
    return lambda pos: main if plan[pos]["kind"] == "main" else f"strongly_{plan[pos]['method_side'].lower()}"
