"""The participant API against its OpenAPI description (``docs/openapi.yaml``).

Every response of the server tests is checked by the ``app`` fixture's client
(``server_contract.ContractClient``); here: the description is served and well formed, the
checker can fail, and the API is fuzzed from the description (schemathesis + hypothesis), on
SQLite and PostgreSQL: no 5xx, every refusal in the documented shape, a refused request stores
nothing (row counts of every table before and after). Examples per operation and mode:
``B2F_FUZZ_EXAMPLES`` (default 100: about 45 s per database on 2 cores); the examples are the
same every run (reproducible CI) unless ``B2F_FUZZ_RANDOM=1``; ``B2F_FUZZ_REPORT=1`` prints the
status codes seen.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import schemathesis
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_schema_conformance,
    status_code_conformance,
)
from server_contract import Contract, contract
from server_support import Walker
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from study.server.models import Base
from study.server.openapi import SPEC_PATH, load_spec

pytest_plugins = ("server_fixtures",)  # fixtures: package_dir, db_url, app, client

EXAMPLES = int(os.environ.get("B2F_FUZZ_EXAMPLES", "100"))
RANDOM = os.environ.get("B2F_FUZZ_RANDOM") == "1"  # new examples each run (default: the same ones)
SCHEMA = schemathesis.openapi.from_dict(load_spec())
OPERATIONS = {op.ok().label: op.ok() for op in SCHEMA.get_all_operations()}
PARTICIPANT_OPS = sorted(label for label in OPERATIONS if "{token}" in label)
#: how far the fuzzed participant got before the fuzzed request
STAGES = ("allocated", "checked", "consented", "started", "viewed", "answered")
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]


def _counts(app) -> dict[str, int]:  # noqa: ANN001
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return {t.name: s.scalar(select(func.count()).select_from(t)) for t in Base.metadata.sorted_tables}


def _participant(app, stage: str) -> Walker:  # noqa: ANN001
    """A new participant (own cookie jar) who got as far as ``stage``."""
    w = Walker(app.test_client(), {"local": f"fuzz-{os.urandom(6).hex()}"})
    w.enter()
    steps = [("device", {"width": 1280, "height": 800}), ("consent", {"agree": True}), ("start", {})]
    for path, body in steps[:STAGES.index(stage) if stage in STAGES[:4] else 3]:
        assert w.post(path, body).status_code == 200
    if stage in ("viewed", "answered"):
        w.view(1, w.state["trials"][0]["duration_s"])
    if stage == "answered":
        assert w.answer(1, w.state["questions"][0]["id"], "slightly_a").status_code == 201
    return w


def _realistic(data: st.DataObject, label: str, w: Walker) -> dict:
    """Valid values the schema cannot know (the package's question ids, the plan's length), so
    positive examples also reach the deeper rules (trial order, viewing, conflicts)."""
    n = len(w.state["trials"])
    questions = [q["id"] for q in w.state["questions"]]
    if label.endswith("/answers"):
        return {"trial": data.draw(st.integers(1, min(n, 3))), "question": data.draw(st.sampled_from(questions))}
    if label.endswith("/events"):
        return {"trial": data.draw(st.integers(0, min(n, 3)))}
    if label.endswith("/device"):
        return {"width": data.draw(st.integers(900, 4000)), "height": data.draw(st.integers(600, 3000))}
    return {}


def test_openapi_is_served_and_well_formed(client):
    served = client.get("/api/openapi.json")
    assert served.status_code == 200 and served.get_json() == load_spec()
    assert served.get_json()["openapi"].startswith("3.1")
    SCHEMA.validate()  # against the OpenAPI 3.1 meta-schema (raises on a malformed description)
    text = SPEC_PATH.read_text(encoding="utf-8")
    assert yaml.safe_load(text) == json.loads(text)  # YAML, in its JSON-compatible style
    assert set(PARTICIPANT_OPS) == {f"{m} /api/s/{{token}}/{p}" for m, p in [
        ("GET", "state"), ("POST", "device"), ("POST", "consent"), ("POST", "start"),
        ("POST", "events"), ("POST", "answers"), ("POST", "complete")]}


def test_openapi_ships_with_the_package():
    # served from package data (a wheel has it); docs/openapi.yaml is the same file
    import tomllib

    import study.server

    assert SPEC_PATH.parent == Path(study.server.__file__).resolve().parent
    repo = Path(__file__).resolve().parents[1]
    assert (repo / "docs" / "openapi.yaml").resolve() == SPEC_PATH
    data = tomllib.loads((repo / "pyproject.toml").read_text(encoding="utf-8"))
    assert "*.yaml" in data["tool"]["setuptools"]["package-data"]["*"]


def test_contract_client_checks_responses_and_can_fail(app, client):
    w = Walker(client)
    w.enter()
    w.to_trials()
    w.answer_all(upto=1)
    assert client.checked >= 8  # state, device, consent, start, events, answers
    assert w.post("answers", {"trial": 1}).status_code == 422  # a documented refusal
    checker = Contract(load_spec())
    with pytest.raises(AssertionError, match="status 418 is not documented"):
        checker.check("POST", "/api/s/x/events", 418, "application/json", {})
    with pytest.raises(AssertionError, match="breaks docs/openapi.yaml"):
        checker.check("POST", "/api/s/x/events", 200, "application/json", {"ok": True, "duplicate": False})
    with pytest.raises(AssertionError, match="breaks docs/openapi.yaml"):  # an undocumented error code
        checker.check("POST", "/api/s/x/answers", 409, "application/json",
                      {"ok": False, "error": "oops", "message": "m"})
    assert contract() is contract()


def test_http_errors_under_api_are_json(app, client):
    @app.get("/api/boom")
    def _boom():  # noqa: ANN202 - a route that fails like a bug would
        raise RuntimeError("boom")

    resp = client.get("/api/boom")
    assert resp.status_code == 500 and resp.get_json()["error"] == "server_error"
    resp = client.get("/api/s/abc/nothing-here")
    assert resp.status_code == 404 and resp.get_json()["error"] == "not_found"
    w = Walker(client, {"local": "nan-body"})
    w.enter()
    resp = client.post(f"/api/s/{w.token}/device", data='{"width": NaN, "height": 800}',
                       headers={"X-CSRF-Token": w.csrf, "Content-Type": "application/json"})
    assert resp.status_code == 400 and resp.get_json()["error"] == "invalid_json"


@pytest.mark.slow
@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE], ids=lambda m: m.value)
@pytest.mark.parametrize("label", PARTICIPANT_OPS)
def test_fuzz_participant_api(app, label, mode):
    operation = OPERATIONS[label]
    seen: dict[int, int] = {}

    @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=not RANDOM,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                     HealthCheck.data_too_large])
    @given(case=operation.as_strategy(generation_mode=mode), stage=st.sampled_from(STAGES),
           realistic=st.booleans(), data=st.data())
    def fuzz(case, stage: str, realistic: bool, data: st.DataObject) -> None:  # noqa: ANN001 - a Case
        w = _participant(app, stage)
        if realistic and mode == GenerationMode.POSITIVE and isinstance(case.body, dict):
            case.body = {**case.body, **_realistic(data, label, w)}
        case.path_parameters = {**(case.path_parameters or {}), "token": w.token}
        if case.method == "POST":  # a real session: the fuzzed part is the body
            case.headers = {**(case.headers or {}), "X-CSRF-Token": w.csrf}
        before = _counts(app)
        response = case.call(app=app)
        seen[response.status_code] = seen.get(response.status_code, 0) + 1
        checks = CHECKS + ([negative_data_rejection] if mode == GenerationMode.NEGATIVE else [])
        case.validate_response(response, checks=checks)
        try:
            body = response.json()
        except ValueError:
            body = None
        if response.status_code >= 400:
            after = _counts(app)
            if body and body.get("error") == "phone":  # documented: a refusal is logged and a
                # provisional (unchecked) allocation is deleted; a checked participant stays
                dropped = 1 if stage == "allocated" else 0
                assert after["participants"] == before["participants"] - dropped
                assert after["refusals"] == before["refusals"] + 1
            elif body and body.get("error") == "not_viewed" and label.endswith("/answers"):  # documented: the
                # partial viewing a trial's answers carried is kept, nothing else
                assert {k: v for k, v in after.items() if k != "events"} == {
                    k: v for k, v in before.items() if k != "events"}
            else:
                assert after == before, f"a refused request ({response.status_code} {body}) stored rows"

    fuzz()
    assert sum(seen.values()) >= min(EXAMPLES, 10), seen
    if os.environ.get("B2F_FUZZ_REPORT"):
        print(label, mode.value, dict(sorted(seen.items())))
