"""``b2f study prolific create/status/approve/bonus/test-study`` against a fake Prolific API: a real
HTTP server on localhost that implements the documented endpoints, checks each request body
against Prolific's schema (400 otherwise), records it, and can be told to fail (5xx) a call."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import pytest
from server_support import make_config, passing_catches
from sqlalchemy import select
from sqlalchemy.orm import Session

from study.platforms import prolific_api
from study.platforms.cli import prolific_main
from study.server import create_app
from study.server.lifecycle import Status
from study.server.models import Participant, PlatformPayment
from study.server.served_study import load_package

pytest_plugins = ("server_fixtures",)
CODE_TYPES = {"COMPLETED", "FAILED_ATTENTION_CHECK", "FOLLOW_UP_STUDY", "GIVE_BONUS", "INCOMPATIBLE_DEVICE",
              "NO_CONSENT", "FIXED_SCREEN_OUT", "OTHER"}
ACTIONS = {"MANUALLY_REVIEW", "AUTOMATICALLY_APPROVE", "AUTOMATICALLY_REJECT", "ADD_TO_PARTICIPANT_GROUP",
           "REMOVE_FROM_PARTICIPANT_GROUP", "DYNAMIC_PAYMENT", "REQUEST_RETURN"}
TOKEN = "test-token"


def study_schema_errors(body: dict[str, Any]) -> list[str]:
    """What Prolific's create-study schema refuses in ``body`` (the fields this toolkit sends)."""
    errors = []
    for key, kind in (("name", str), ("description", str), ("external_study_url", str), ("prolific_id_option", str),
                      ("completion_codes", list), ("total_available_places", int), ("reward", int),
                      ("estimated_completion_time", int)):
        if not isinstance(body.get(key), kind) or isinstance(body.get(key), bool):
            errors.append(f"{key}: required {kind.__name__}")
    if body.get("prolific_id_option") not in ("question", "url_parameters", "not_required"):
        errors.append("prolific_id_option")
    url = str(body.get("external_study_url", ""))
    for placeholder in ("{{%PROLIFIC_PID%}}", "{{%STUDY_ID%}}", "{{%SESSION_ID%}}"):
        if placeholder not in url:
            errors.append(f"external_study_url lacks {placeholder}")
    codes = body.get("completion_codes") or []
    if len({c.get("code") for c in codes}) != len(codes):
        errors.append("completion_codes: codes must be unique")
    for c in codes:
        if c.get("code_type") not in CODE_TYPES or not c.get("code"):
            errors.append(f"completion_codes: bad {c}")
        if not c.get("actions") or any(a.get("action") not in ACTIONS for a in c["actions"]):
            errors.append(f"completion_codes: bad actions {c.get('actions')}")
    if not set(body.get("device_compatibility", [])) <= {"desktop", "tablet", "mobile"}:
        errors.append("device_compatibility")
    for f in body.get("filters", []):
        if not isinstance(f.get("filter_id"), str) or not ({"selected_values", "selected_range"} & set(f)):
            errors.append(f"filters: bad {f}")
    for key in ("total_available_places", "reward", "estimated_completion_time"):
        if isinstance(body.get(key), int) and body[key] < 1:
            errors.append(f"{key} must be >= 1")
    return errors


class FakeProlific:
    """The fake API's state: studies, submissions, bonuses; ``fail`` maps ``"METHOD /path"`` to a
    list of HTTP statuses to answer first (then it works)."""

    def __init__(self) -> None:
        self.requests: list[tuple[str, str, Any]] = []
        self.studies: dict[str, dict] = {}
        self.submissions: dict[str, list[dict]] = {}
        self.bulks: dict[str, dict] = {}
        self.paid: list[tuple[str, str]] = []  # (participant, amount) per payment made
        self.approved: list[str] = []
        self.fail: dict[str, list[int]] = {}

    def handle(self, method: str, path: str, body: Any) -> tuple[int, Any]:
        self.requests.append((method, path, body))
        planned = self.fail.get(f"{method} {path}")
        if planned:
            return planned.pop(0), {"error": {"detail": "Service temporarily unavailable"}}
        if method == "POST" and path == "/api/v1/studies/":
            errors = study_schema_errors(body)
            if errors:
                return 400, {"error": {"detail": errors}}
            sid = f"S{len(self.studies) + 1:023d}"
            self.studies[sid] = {"id": sid, "status": "UNPUBLISHED", **body}
            return 201, self.studies[sid]
        parts = path.strip("/").split("/")
        if method == "POST" and parts[:3] == ["api", "v1", "studies"] and parts[4:] == ["transition"]:
            if body != {"action": "PUBLISH"}:
                return 400, {"error": {"detail": "action"}}
            self.studies[parts[3]]["status"] = "ACTIVE"
            return 200, self.studies[parts[3]]
        if method == "POST" and parts[:3] == ["api", "v1", "studies"] and parts[4:] == ["test-study"]:
            return 200, {"study_id": parts[3], "study_url": f"https://app.prolific.com/studies/{parts[3]}/test"}
        if method == "GET" and parts[:3] == ["api", "v1", "studies"] and len(parts) == 4:
            study = self.studies.get(parts[3])
            return (200, study) if study else (404, {"error": {"detail": "Not found"}})
        if method == "GET" and parts[:3] == ["api", "v1", "studies"] and parts[4:] == ["submissions"]:
            return 200, {"results": self.submissions.get(parts[3], []), "_links": {"next": {"href": None}}}
        if method == "POST" and parts[:3] == ["api", "v1", "submissions"] and parts[4:] == ["transition"]:
            if body != {"action": "APPROVE"}:
                return 400, {"error": {"detail": "action"}}
            for subs in self.submissions.values():
                for s in subs:
                    if s["id"] == parts[3]:
                        if s["status"] != "AWAITING REVIEW":
                            return 400, {"error": {"detail": "not awaiting review"}}
                        s["status"] = "APPROVED"
                        self.approved.append(s["id"])
                        return 200, s
            return 404, {"error": {"detail": "Not found"}}
        if method == "POST" and path == "/api/v1/submissions/bonus-payments/":
            if set(body) != {"study_id", "csv_bonuses"} or not isinstance(body["csv_bonuses"], str):
                return 400, {"error": {"detail": "study_id and csv_bonuses are required"}}
            rows = [line.split(",") for line in body["csv_bonuses"].strip().split("\n")]
            known = {s["participant_id"] for s in self.submissions.get(body["study_id"], [])}
            if any(len(r) != 2 or r[0] not in known for r in rows):
                return 400, {"error": {"detail": "participant ids are not in the study"}}
            bid = f"B{len(self.bulks) + 1}"
            self.bulks[bid] = {"id": bid, "rows": rows}
            return 201, {"id": bid, "study": body["study_id"], "total_amount": 0}
        if method == "POST" and parts[:3] == ["api", "v1", "bulk-bonus-payments"] and parts[4:] == ["pay"]:
            self.paid += [tuple(r) for r in self.bulks[parts[3]]["rows"]]  # not idempotent, as documented
            return 202, {}
        return 404, {"error": {"detail": f"no such endpoint {method} {path}"}}


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch):
    state = FakeProlific()

    class Handler(BaseHTTPRequestHandler):
        def _serve(self, method: str) -> None:
            if self.headers.get("Authorization") != f"Token {TOKEN}":
                code, body = 401, {"error": {"detail": "Invalid token"}}
            else:
                raw = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                code, body = state.handle(method, self.path, json.loads(raw) if raw else None)
            data = json.dumps(body).encode()
            self.send_response(code)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def do_GET(self) -> None:  # noqa: N802
            self._serve("GET")

        def do_POST(self) -> None:  # noqa: N802
            self._serve("POST")

        def log_message(self, *args: Any) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    monkeypatch.setenv("PROLIFIC_TOKEN", TOKEN)
    monkeypatch.setenv("PROLIFIC_API_URL", f"http://127.0.0.1:{server.server_port}")
    monkeypatch.setenv("PROLIFIC_BACKOFF_S", "0.01")
    yield state
    server.shutdown()
    server.server_close()


@pytest.fixture
def served(package_dir: Path, tmp_path: Path):
    """The test package with Prolific settings and a study database in its own instance folder."""
    import shutil

    pkg = tmp_path / "pkg"
    shutil.copytree(package_dir, pkg, ignore=shutil.ignore_patterns("instance"))
    manifest = json.loads((pkg / "manifest.json").read_text())
    manifest["study"]["platforms"]["prolific"].update(
        {"problem_code": "PR0BLEM", "reward_cents": 250, "places": 40, "minutes": 12,
         "filters": [{"filter_id": "approval_rate", "selected_range": {"lower": 95}}],
         "block_studies": ["60aaaaaaaaaaaaaaaaaaaaaa"]})
    (pkg / "manifest.json").write_text(json.dumps(manifest))
    app = create_app(make_config(pkg, f"sqlite:///{pkg / 'instance' / 'study.sqlite3'}", tmp_path,
                                 INSTANCE_PATH=str(pkg / "instance")))
    yield pkg, app
    app.extensions["b2f_study_db.engine"].dispose()


def _take_part(app: Any, pid: str, session_id: str, complete: bool = True) -> None:
    from server_support import Walker

    w = Walker(app.test_client(), {"PROLIFIC_PID": pid, "STUDY_ID": "S1", "SESSION_ID": session_id})
    w.enter()
    w.to_trials()
    if complete:
        w.answer_all(passing_catches(app, w.token))
        assert w.post("complete").status_code == 200


def test_create_sends_a_draft_that_fits_prolifics_schema(fake, served, capsys):
    pkg, _app = served
    assert prolific_main(["create", str(pkg), "--url", "https://study.example", "--places", "30"]) == 0
    (method, path, body), = fake.requests
    assert (method, path) == ("POST", "/api/v1/studies/") and study_schema_errors(body) == []
    assert body["total_available_places"] == 30 and body["reward"] == 250 and body["estimated_completion_time"] == 12
    assert body["device_compatibility"] == ["desktop"] and body["prolific_id_option"] == "url_parameters"
    assert [(c["code"], c["code_type"]) for c in body["completion_codes"]] == [
        ("C0MPLETE", "COMPLETED"), ("FA1LED", "FAILED_ATTENTION_CHECK"), ("PR0BLEM", "OTHER")]
    assert {"filter_id": "previous_studies", "selected_values": ["60aaaaaaaaaaaaaaaaaaaaaa"]} in body["filters"]
    assert f"created Prolific study {next(iter(fake.studies))} (draft)" in capsys.readouterr().out
    # --publish transitions it; --dry-run prints and sends nothing
    assert prolific_main(["create", str(pkg), "--url", "https://study.example", "--publish"]) == 0
    assert fake.requests[-1][1].endswith("/transition/") and fake.requests[-1][2] == {"action": "PUBLISH"}
    n = len(fake.requests)
    assert prolific_main(["create", str(pkg), "--url", "https://study.example", "--dry-run", "--publish"]) == 0
    out = capsys.readouterr().out
    assert len(fake.requests) == n and "DRY RUN POST" in out and '"code_type": "FAILED_ATTENTION_CHECK"' in out


def test_errors_are_one_line_and_5xx_is_retried_but_create_is_not(fake, served, monkeypatch):
    pkg, _app = served
    body = {**prolific_api.study_request(load_package(pkg), "https://s.example"), "reward": 0}
    with pytest.raises(ValueError, match=r"^Prolific API POST /api/v1/studies/: HTTP 400: .*reward must be >= 1"):
        prolific_api.make_client().request("POST", "/api/v1/studies/", body)
    with pytest.raises(ValueError, match="--reward-cents must be >= 1"):
        prolific_main(["create", str(pkg), "--url", "https://study.example", "--reward-cents", "0"])
    fake.fail["POST /api/v1/studies/"] = [503]
    with pytest.raises(prolific_api.ProlificError, match="HTTP 503") as err:
        prolific_main(["create", str(pkg), "--url", "https://study.example"])
    assert "\n" not in str(err.value) and not fake.studies  # sent once: no second draft
    fake.studies["S1"] = {"id": "S1", "name": "x", "status": "ACTIVE"}
    fake.fail["GET /api/v1/studies/S1/"] = [503, 502]
    assert prolific_api.study_status(prolific_api.make_client(), "S1")["status"] == "ACTIVE"
    assert [p for m, p, _b in fake.requests if p == "/api/v1/studies/S1/"] == ["/api/v1/studies/S1/"] * 3
    fake.fail["GET /api/v1/studies/S1/"] = [500] * 5
    with pytest.raises(prolific_api.ProlificError, match="HTTP 500"):
        prolific_api.study_status(prolific_api.make_client(), "S1")
    monkeypatch.delenv("PROLIFIC_TOKEN")
    with pytest.raises(ValueError, match="PROLIFIC_TOKEN is not set"):
        prolific_main(["status", "S1"])


def test_approve_is_reconciled_and_skips_what_the_database_lacks(fake, served, capsys):
    pkg, app = served
    _take_part(app, "P1", "SUB1")
    _take_part(app, "P3", "SUB3", complete=False)
    fake.studies["S1"] = {"id": "S1", "status": "ACTIVE"}
    fake.submissions["S1"] = [
        {"id": "SUB1", "participant_id": "P1", "status": "AWAITING REVIEW", "study_code": "C0MPLETE"},
        {"id": "SUB2", "participant_id": "P2", "status": "AWAITING REVIEW", "study_code": "C0MPLETE"},
        {"id": "SUB3", "participant_id": "P3", "status": "AWAITING REVIEW", "study_code": "C0MPLETE"},
    ]
    assert prolific_main(["approve", "S1", "--package", str(pkg), "--dry-run"]) == 0
    assert fake.approved == [] and "DRY RUN POST" in capsys.readouterr().out
    assert prolific_main(["approve", "S1", "--package", str(pkg)]) == 0
    out = capsys.readouterr().out
    assert fake.approved == ["SUB1"]
    assert "FLAGGED SUB2 (participant P2): unknown to the study database" in out
    assert "FLAGGED SUB3 (participant P3): submitted without completing" in out
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        status = {p.assignment_id: Status(p.status) for p in s.scalars(select(Participant))}
    assert status == {"SUB1": Status.CREDITED, "SUB3": Status.STARTED}
    assert prolific_main(["approve", "S1", "--package", str(pkg)]) == 0  # nothing awaits review now
    assert fake.approved == ["SUB1"]


def test_a_retried_bonus_pays_once(fake, served, tmp_path, capsys):
    pkg, app = served
    _take_part(app, "P1", "SUB1")
    _take_part(app, "P4", "SUB4")
    fake.submissions["S1"] = [{"id": "SUB1", "participant_id": "P1", "status": "APPROVED"},
                              {"id": "SUB4", "participant_id": "P4", "status": "APPROVED"}]
    bonus = tmp_path / "bonus.csv"
    bonus.write_text("participant_id,amount\nP1,1.50\nNOBODY,2.00\n")
    assert prolific_main(["bonus", "S1", "--package", str(pkg), "--csv", str(bonus), "--dry-run"]) == 0
    assert fake.paid == [] and "would pay 1 bonus(es), 1.50" in capsys.readouterr().out
    assert prolific_main(["bonus", "S1", "--package", str(pkg), "--csv", str(bonus)]) == 0
    out = capsys.readouterr().out
    assert fake.paid == [("P1", "1.50")] and "SKIPPED NOBODY" in out
    assert prolific_main(["bonus", "S1", "--package", str(pkg), "--csv", str(bonus)]) == 0  # the rerun
    assert fake.paid == [("P1", "1.50")] and "paid 0 bonus(es), 0.00 in all; 1 already paid" in capsys.readouterr().out
    # a pay call that gets no answer (here a 502 after the bulk payment was set up): unconfirmed,
    # a rerun pays nothing; --repay-unconfirmed (after checking on Prolific) pays it
    bonus.write_text("P1,1.50\nP4,0.75\n")
    fake.fail["POST /api/v1/bulk-bonus-payments/B2/pay/"] = [502]
    with pytest.raises(prolific_api.ProlificError, match="unconfirmed"):
        prolific_main(["bonus", "S1", "--package", str(pkg), "--csv", str(bonus)])
    assert prolific_main(["bonus", "S1", "--package", str(pkg), "--csv", str(bonus)]) == 0
    assert "UNCONFIRMED P4" in capsys.readouterr().out and fake.paid == [("P1", "1.50")]
    assert prolific_main(["bonus", "S1", "--package", str(pkg), "--csv", str(bonus), "--repay-unconfirmed"]) == 0
    assert fake.paid == [("P1", "1.50"), ("P4", "0.75")]
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        ledger = {(p.participant, p.amount_cents, p.state) for p in s.scalars(select(PlatformPayment))}
    assert ledger == {("P1", 150, "paid"), ("P4", 75, "paid")}
    bonus.write_text("P1,1.505\n")
    with pytest.raises(ValueError, match=r"bonus.csv: line 1: amount '1.505' must be positive"):
        prolific_main(["bonus", "S1", "--package", str(pkg), "--csv", str(bonus)])


def test_test_study_and_status(fake, served, capsys):
    pkg, app = served
    _take_part(app, "P1", "SUB1")
    fake.studies["S1"] = {"id": "S1", "name": "x", "status": "UNPUBLISHED"}
    fake.submissions["S1"] = [{"id": "SUB1", "participant_id": "P1", "status": "AWAITING REVIEW",
                               "study_code": "WRONG"}]
    assert prolific_main(["test-study", "S1"]) == 0
    assert "https://app.prolific.com/studies/S1/test" in capsys.readouterr().out
    assert prolific_main(["status", "S1", "--package", str(pkg)]) == 0
    out = capsys.readouterr().out
    assert '"AWAITING REVIEW": 1' in out and "FLAGGED SUB1 (participant P1): completion code differs" in out
