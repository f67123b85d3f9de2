"""Fixtures and helpers shared by the ``test_server_*`` files (imported by each of them).

``db_url`` is parametrized over SQLite and a real PostgreSQL server (``B2F_TEST_POSTGRES_URL`` or a
throwaway cluster, see ``pg_cluster.py``), so every route test runs on both.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Any

import pg_cluster
import pytest
from conftest import require
from study_package_factory import write_package

from study.server import create_app

SUBMIT_HOST = "http://127.0.0.1:9"  # a turkSubmitTo stand-in host allowed in tests
MTURK_QS = {"hitId": "HIT1", "assignmentId": "ASG1", "workerId": "WORKER1",
            "turkSubmitTo": SUBMIT_HOST}


@pytest.fixture(scope="session")
def package_dir(tmp_path_factory: pytest.TempPathFactory, ffmpeg_exe: str) -> Path:
    """A small valid package: 8 clips x 2 experiments, both side orders, catches, practice."""
    return write_package(tmp_path_factory.mktemp("package"), ffmpeg_exe)


@pytest.fixture(scope="session")
def pg_admin_url():
    """Admin URL of a PostgreSQL server for this test session."""
    url = os.environ.get("B2F_TEST_POSTGRES_URL")
    if url:
        yield url
        return
    ok, why = pg_cluster.can_start()
    require(ok, why)
    try:
        cluster = pg_cluster.throwaway_cluster()
        url = cluster.__enter__()
    except Exception as exc:  # noqa: BLE001 - any failure to start means "no PostgreSQL here"
        require(False, f"could not start a throwaway PostgreSQL cluster: {exc}")
    try:
        yield url
    finally:
        cluster.__exit__(None, None, None)


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path):
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'study.sqlite3'}"
        return
    admin = request.getfixturevalue("pg_admin_url")
    name = f"b2f_test_{secrets.token_hex(6)}"
    url = pg_cluster.create_database(admin, name)
    yield url
    pg_cluster.drop_database(admin, name)


def make_config(package_dir: Path, db_url: str, tmp_path: Path, **overrides: Any) -> dict[str, Any]:
    return {"PACKAGE_DIR": str(package_dir), "DATABASE_URL": db_url, "SECRET_KEY": "test-secret",
            "ADMIN_SECRET": "admin-pw", "INSTANCE_PATH": str(tmp_path / "instance"),
            "TURK_SUBMIT_HOSTS": ["https://www.mturk.com", SUBMIT_HOST], **overrides}


@pytest.fixture
def app(package_dir: Path, db_url: str, tmp_path: Path):
    app = create_app(make_config(package_dir, db_url, tmp_path))
    yield app
    app.extensions["b2f_study_db.engine"].dispose()


@pytest.fixture
def client(app):
    return app.test_client()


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

    def answer_all(self, response: str = "slightly_a", upto: int | None = None) -> None:
        questions = [q["id"] for q in self.state["questions"]]
        for t in self.state["trials"][:upto]:
            if set(self.state["answered"].get(str(t["trial"]), {})) == set(questions):
                continue  # already held
            self.view(t["trial"], t["duration_s"])
            for q in questions:
                resp = self.answer(t["trial"], q, response)
                assert resp.status_code == 201, resp.get_json()
