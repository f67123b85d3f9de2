"""Server-side timing evidence (``study.server.timing``): the server's own receipt times against
the videos' durations; the export's ``timing_flag``, the admin page, the ``server_timing``
exclusion rule, and the upgrade of a database from before these columns."""

from __future__ import annotations

import csv
import secrets
import time
from datetime import datetime, timedelta, timezone

import pandas as pd
import pytest
from server_support import Walker, make_config, passing_catches
from sqlalchemy import create_engine, inspect, select, text
from sqlalchemy.orm import Session

from analysis.exclude import DEFAULT_RULES, apply_exclusions
from analysis.load import load_responses
from study.server import create_app
from study.server.models import Participant
from study.server.timing import MIN_WALL_FRACTION, TIMING_SLACK_S, too_fast
from toolkit.cli import main as b2f_main

pytest_plugins = ("server_fixtures",)  # fixtures: package_dir, db_url, app, client

T0 = datetime(2026, 1, 1, 12, 0, tzinfo=timezone.utc)


def test_too_fast_is_the_documented_inequality():
    # by hand: 3 trials of 4 s -> floor 0.95 * 12 - 1 = 10.4 s after start
    floor = MIN_WALL_FRACTION * 12 - TIMING_SLACK_S
    assert floor == pytest.approx(10.4)
    assert too_fast(T0, T0 + timedelta(seconds=10.3), floor)
    assert not too_fast(T0, T0 + timedelta(seconds=10.5), floor)
    assert not too_fast(T0, T0 + timedelta(hours=2), floor)  # late (queued) is never too fast
    assert not too_fast(None, T0, floor)  # started before the server kept the time: not judged
    assert too_fast(T0.replace(tzinfo=None), T0 + timedelta(seconds=1), floor)  # naive = UTC (SQLite)


def _export(db_url: str, tmp_path) -> list[dict[str, str]]:  # noqa: ANN001
    out = tmp_path / f"responses-{secrets.token_hex(4)}.csv"
    assert b2f_main(["study", "export", "--db", db_url, "--out", str(out)]) == 0
    with open(out, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _pid(app, w: Walker) -> str:  # noqa: ANN001
    from study.server.tokens import read_participant_token

    with app.app_context():
        return read_participant_token(w.token)


def _flag(app, w: Walker) -> str | None:  # noqa: ANN001
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return s.get(Participant, _pid(app, w)).timing_flag


def _run(w: Walker, app) -> None:  # noqa: ANN001
    """Every trial: play, ended (full viewing per the page's own report) and the answers."""
    w.answer_all(passing_catches(app, w.token))
    assert w.post("complete").status_code == 200


def test_scripted_client_is_flagged_and_offline_burst_is_not(app, client, db_url, tmp_path):
    # a scripted worker: claims a full viewing of every video and answers all trials in < 1 s
    bot = Walker(app.test_client(), {"local": "scripted"})
    bot.enter()
    bot.to_trials()
    t0 = time.monotonic()
    _run(bot, app)
    assert time.monotonic() - t0 < 1.0, "the scripted client must answer everything within a second"
    # a participant who watched normally while offline: the page queued every event and answer
    # and they reach the server late, in one burst
    honest = Walker(app.test_client(), {"local": "offline"})
    honest.enter()
    honest.to_trials()
    total_s = sum(t["duration_s"] for t in honest.state["trials"])
    time.sleep(total_s + 0.5)  # watching every video (offline)
    t1 = time.monotonic()
    _run(honest, app)  # the queue flushes
    assert time.monotonic() - t1 < 1.0
    assert "after start" in (_flag(app, bot) or "") and _flag(app, honest) is None
    ids = {"scripted": _pid(app, bot), "offline": _pid(app, honest)}
    by = {r["participant"]: r["timing_flag"] for r in _export(db_url, tmp_path)}
    assert by[ids["scripted"]] == "true" and by[ids["offline"]] == "false"
    # the admin page lists the flagged participant (and only that one)
    summary = client.get("/admin/summary.json", auth=("admin", "admin-pw")).get_json()
    assert [f["participant"] for f in summary["timing_flags"]] == [ids["scripted"]]
    page = client.get("/admin/", auth=("admin", "admin-pw")).get_data(as_text=True)
    assert ids["scripted"] in page and ids["offline"] not in page
    # the analysis reads the column and the optional rule excludes the scripted participant
    out = tmp_path / "responses.csv"
    assert b2f_main(["study", "export", "--db", db_url, "--out", str(out)]) == 0
    data = load_responses(out)
    assert data["timing_flag"].dtype == "boolean"
    ex = apply_exclusions(data, [*DEFAULT_RULES, "server_timing"])
    assert set(ex.exclusions.loc[ex.exclusions["rule"] == "server_timing", "participant"]) == {ids["scripted"]}
    assert "server_timing" not in DEFAULT_RULES


def test_a_replayed_queue_is_never_flagged_by_its_resends(app, db_url):
    """Resends of already acknowledged answers (same key) arrive later still: stored once, no flag."""
    w = Walker(app.test_client(), {"local": "resend"})
    w.enter()
    w.to_trials()
    trial = w.state["trials"][0]
    time.sleep(trial["duration_s"])
    w.view(1, trial["duration_s"])
    q = w.state["questions"][0]["id"]
    assert w.answer(1, q, "slightly_a", key="resend-key-1").status_code == 201
    assert w.answer(1, q, "slightly_a", key="resend-key-1").status_code == 200
    assert _flag(app, w) is None


def test_export_of_participants_started_before_the_upgrade_is_not_judged(app, client, db_url, tmp_path):
    w = Walker(client)
    w.enter()
    w.to_trials()
    w.answer_all(upto=1)
    with Session(app.extensions["b2f_study_db.engine"]) as s:  # as an older server left it
        s.execute(text("UPDATE participants SET trials_started_at = NULL, timing_flag = NULL"))
        s.commit()
    rows = _export(db_url, tmp_path)
    assert rows and {r["timing_flag"] for r in rows} == {""}
    data = load_responses(tmp_path / next(p.name for p in tmp_path.glob("responses-*.csv")))
    assert data["timing_flag"].isna().all()
    assert apply_exclusions(data, ["server_timing"]).exclusions.empty


def test_an_older_database_is_upgraded_or_refused_clearly(package_dir, db_url, tmp_path):
    cfg = make_config(package_dir, db_url, tmp_path)
    app = create_app(cfg)
    w = Walker(app.test_client())
    w.enter()
    w.to_trials()
    engine = app.extensions["b2f_study_db.engine"]
    with engine.begin() as conn:  # the schema of the first release
        conn.execute(text("ALTER TABLE participants DROP COLUMN trials_started_at"))
        conn.execute(text("ALTER TABLE participants DROP COLUMN timing_flag"))
    engine.dispose()
    with pytest.raises(ValueError, match=r"lacks columns participants\.trials_started_at, "
                                         r"participants\.timing_flag: run 'b2f study init-db"):
        create_app({**cfg, "CREATE_TABLES": False})
    assert b2f_main(["study", "init-db", "--db", db_url]) == 0  # adds the columns, keeps the rows
    check = create_engine(db_url)
    try:
        cols = {c["name"] for c in inspect(check).get_columns("participants")}
        assert {"trials_started_at", "timing_flag"} <= cols
        with Session(check) as s:
            assert s.scalar(select(Participant.trials_started_at)) is None  # old row: not judged
    finally:
        check.dispose()
    app2 = create_app({**cfg, "CREATE_TABLES": False})  # upgraded: starts, and the participant goes on
    w.client = app2.test_client()
    w.refresh()
    w.answer_all(upto=1)
    app2.extensions["b2f_study_db.engine"].dispose()


def test_server_timing_rule_reads_the_flag():
    base = {"study": "s", "experiment": "e", "platform": "local", "worker_hash": None, "kind": "main",
            "stimulus": "x", "clip": "c", "method_side": "A", "baseline": "b", "question": "naturalness",
            "response": "slightly_a", "rt_ms": 900, "plays": 1, "completed": True, "trial": 1,
            "answered_at": "2026-01-01T00:00:00+00:00"}
    data = pd.DataFrame([{**base, "participant": p, "timing_flag": f}
                         for p, f in [("bot", True), ("ok", False), ("old", pd.NA)]])
    ex = apply_exclusions(data.astype({"timing_flag": "boolean"}), ["server_timing"])
    assert ex.exclusions["participant"].tolist() == ["bot"]
    assert apply_exclusions(data.drop(columns="timing_flag"), ["server_timing"]).exclusions.empty
