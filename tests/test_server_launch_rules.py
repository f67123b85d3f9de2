"""Issue 39: one consent rule for ``b2f study serve`` and gunicorn's ``create_app`` (a pilot
package excepted), and one slot rule: a participant's slot is held for the resume window
(``[presentation] resume_hours``), freed earlier only by an explicit end. SQLite, Flask test client."""

from __future__ import annotations

import json
import logging
import shutil
from datetime import timedelta
from pathlib import Path

import pytest
from server_support import MTURK_QS, Walker, make_config, started_walker
from sqlalchemy import select
from sqlalchemy.orm import Session

from study.manifest.cli import check_main
from study.server import create_app
from study.server.assignment import counts_toward_fill
from study.server.cli import serve_main
from study.server.lifecycle import Status
from study.server.models import Participant

pytest_plugins = ("server_fixtures",)  # package_dir: the factory's package (8 clips x 2 experiments)
HOUR = timedelta(hours=1)
SECOND = timedelta(seconds=1)


def _copy(package_dir: Path, dst: Path, *, consent: dict | None = None, pilot: bool = False,
          resume_hours: float | None = None) -> Path:
    """The package with another consent / pilot flag / resume window written into its manifest."""
    shutil.copytree(package_dir, dst, ignore=shutil.ignore_patterns("instance"))
    manifest = json.loads((dst / "manifest.json").read_text())
    if consent is not None:
        manifest["study"]["texts"] = {"consent": consent}
    if pilot:
        manifest["study"]["pilot"] = True
    if resume_hours is not None:
        manifest["study"]["presentation"]["resume_hours"] = resume_hours
    (dst / "manifest.json").write_text(json.dumps(manifest))
    return dst


def _app(package: Path, tmp_path: Path, **overrides):  # noqa: ANN202 - Flask app
    return create_app(make_config(package, f"sqlite:///{tmp_path / 'db.sqlite3'}", tmp_path, **overrides))


# --- one consent rule ----------------------------------------------------------------------------
def test_serve_and_create_app_refuse_an_incomplete_consent_with_one_message(package_dir, tmp_path):
    bare = _copy(package_dir, tmp_path / "bare", consent={"researcher": "Dr Ada Example"})
    with pytest.raises(ValueError) as app_error:  # the gunicorn path (only logged before)
        _app(bare, tmp_path)
    with pytest.raises(ValueError) as serve_error:
        serve_main([str(bare), "--port", "0", "--instance", str(tmp_path / "serve-instance")])
    message = str(app_error.value)
    assert message == str(serve_error.value) and "\n" not in message
    assert message.startswith(str(bare / "manifest.json")) and "lacks contact, approval" in message
    assert "[study] pilot = true" in message
    assert check_main([str(bare), "--no-decode", "--no-hash"]) == 1  # the check reports the same


def test_a_pilot_package_is_served_with_a_warning_and_pilot_participants(package_dir, tmp_path, caplog,
                                                                          capsys):
    pilot = _copy(package_dir, tmp_path / "pilot", consent={}, pilot=True)
    with caplog.at_level(logging.WARNING, logger="study.server.app"):
        app = _app(pilot, tmp_path)
    assert "a pilot package" in caplog.text and "lacks researcher, contact, approval" in caplog.text
    Walker(app.test_client(), {**MTURK_QS, "workerId": "P1", "assignmentId": "PA1"}).enter()
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        assert s.scalars(select(Participant.pilot)).one() is True  # left out of b2f study export
    app.extensions["b2f_study_db.engine"].dispose()
    assert check_main([str(pilot), "--no-decode", "--no-hash"]) == 0
    assert "warning: consent:" in capsys.readouterr().out


# --- one slot rule -------------------------------------------------------------------------------
@pytest.mark.parametrize(("age", "holds"), [(24 * HOUR - SECOND, True), (24 * HOUR, True),
                                            (24 * HOUR + SECOND, False)])
def test_a_started_participant_fills_the_slot_for_the_resume_window(age, holds):
    from datetime import datetime, timezone

    started = datetime(2026, 1, 1, tzinfo=timezone.utc)
    for status in (Status.CHECKED, Status.CONSENTED, Status.STARTED):
        assert counts_toward_fill(status, started, started + age, 24 * HOUR, 15 * 60 * SECOND) is holds
    assert counts_toward_fill(Status.ENDED, started, started + SECOND, 24 * HOUR) is False  # explicit end


def _age(app, assignment: str, age: timedelta) -> None:  # noqa: ANN001
    """Move the participant of ``assignment``'s start ``age`` into the past."""
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        p = s.scalars(select(Participant).where(Participant.assignment_id == assignment)).one()
        p.started_at = p.started_at - age
        s.commit()


def _experiments(app) -> dict[str, str]:  # noqa: ANN001
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return dict(s.execute(select(Participant.assignment_id, Participant.experiment)).all())


@pytest.mark.parametrize(("age", "w2_gets"), [(2 * HOUR - SECOND, "misaligned"), (2 * HOUR + SECOND, "static")])
def test_the_slot_is_held_until_the_resume_window_ends(package_dir, tmp_path, age, w2_gets):
    # resume_hours = 2: the window is the study's setting, not a server constant (the old
    # START_TIMEOUT_S of 1 h gave W1's slot away after an hour, while W1 could still resume)
    app = _app(_copy(package_dir, tmp_path / "p", resume_hours=2), tmp_path)
    w1 = started_walker(app.test_client(), {**MTURK_QS, "workerId": "W1", "assignmentId": "A1"})  # -> static
    _age(app, "A1", age)
    Walker(app.test_client(), {**MTURK_QS, "workerId": "W2", "assignmentId": "A2"}).enter()
    assert _experiments(app) == {"A1": "static", "A2": w2_gets}
    assert w1.refresh()["status"] == ("started" if w2_gets == "misaligned" else "ended")  # resumes, or expired
    app.extensions["b2f_study_db.engine"].dispose()


def test_an_explicit_end_frees_the_slot_at_once(package_dir, tmp_path):
    app = _app(package_dir, tmp_path)  # resume_hours: the default 24
    started_walker(app.test_client(), {**MTURK_QS, "workerId": "W1", "assignmentId": "A1"})  # -> static
    _age(app, "A1", 23 * HOUR)
    Walker(app.test_client(), {**MTURK_QS, "workerId": "W2", "assignmentId": "A2"}).enter()
    assert _experiments(app)["A2"] == "misaligned"  # W1 still holds 'static' 23 h in
    with Session(app.extensions["b2f_study_db.engine"]) as s:  # the server ends W1 (failed checks)
        p = s.scalars(select(Participant).where(Participant.assignment_id == "A1")).one()
        p.status, p.ended = int(Status.ENDED), "failed_checks"
        s.commit()
    Walker(app.test_client(), {**MTURK_QS, "workerId": "W3", "assignmentId": "A3"}).enter()
    assert _experiments(app)["A3"] == "static"
    app.extensions["b2f_study_db.engine"].dispose()


def test_the_old_start_timeout_setting_is_refused(package_dir, tmp_path):
    with pytest.raises(ValueError, match=r"^START_TIMEOUT_S is no longer a setting: .*resume_hours"):
        _app(package_dir, tmp_path, START_TIMEOUT_S=3600)
