"""MTurk and Prolific commands, with botocore's Stubber (no network) and a real SQLite database."""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import pytest
from botocore.stub import ANY, Stubber
from server_support import MTURK_QS, Walker, passing_catches

from study.platforms import mturk, prolific
from study.platforms.cli import mturk_main, prolific_main
from study.server.lifecycle import Status
from study.server.models import Participant

pytest_plugins = ("server_fixtures",)


@pytest.fixture
def mt():
    client = mturk.make_client(aws_access_key_id="testing", aws_secret_access_key="testing")
    with Stubber(client) as stub:
        yield client, stub
        stub.assert_no_pending_responses()


def test_sandbox_is_the_default():
    c = mturk.make_client(aws_access_key_id="x", aws_secret_access_key="x")
    assert c.meta.endpoint_url == mturk.SANDBOX_ENDPOINT
    live = mturk.make_client(live=True, aws_access_key_id="x", aws_secret_access_key="x")
    assert live.meta.endpoint_url == mturk.LIVE_ENDPOINT


def test_external_question_and_qualifications():
    xml = mturk.external_question_xml("https://study.example/?a=1&b=2")
    assert "<ExternalURL>https://study.example/?a=1&amp;b=2</ExternalURL>" in xml
    with pytest.raises(ValueError, match="https"):
        mturk.external_question_xml("http://study.example/")
    reqs = mturk.qualification_requirements({"approval_rate": 95, "number_approved": 100, "locale": ["US", "GB"]})
    assert [r["QualificationTypeId"] for r in reqs] == [mturk.QUAL_APPROVAL_RATE, mturk.QUAL_NUMBER_APPROVED, mturk.QUAL_LOCALE]
    assert reqs[2]["LocaleValues"] == [{"Country": "US"}, {"Country": "GB"}]
    with pytest.raises(ValueError, match="unknown MTurk qualification"):
        mturk.qualification_requirements({"age": 18})


def test_create_hit(mt, package_dir):
    from study.server.served_study import load_package

    client, stub = mt
    package = load_package(package_dir)
    expected = {
        "MaxAssignments": 20, "LifetimeInSeconds": 3600, "AssignmentDurationInSeconds": 1800,
        "AutoApprovalDelayInSeconds": 3 * 24 * 3600, "Reward": "1.50",  # the factory's platforms.mturk.reward
        "Title": package.title, "Keywords": ANY, "Description": ANY,
        "Question": mturk.external_question_xml("https://study.example/"),
        "QualificationRequirements": mturk.qualification_requirements(
            {"approval_rate": 95, "number_approved": 100, "locale": ["US", "GB"]}),
        "UniqueRequestToken": ANY, "RequesterAnnotation": "b2f-test",
    }
    stub.add_response("create_hit", {"HIT": {"HITId": "H1", "HITGroupId": "G1"}}, expected)
    stub.add_response("create_hit", {"HIT": {"HITId": "H1", "HITGroupId": "G1"}}, expected)
    spec = mturk.HitSpec(url="https://study.example/", max_assignments=20, lifetime_s=3600, duration_s=1800)
    assert mturk.create_hit(client, package, spec)["HITId"] == "H1"
    mturk.create_hit(client, package, spec)  # a retry (same token: see the next test)


def test_create_hit_token_is_deterministic(package_dir):
    from study.server.served_study import load_package

    package = load_package(package_dir)
    seen = []

    class Recorder:
        def create_hit(self, **kw):  # noqa: ANN003, ANN201
            seen.append(kw["UniqueRequestToken"])
            return {"HIT": {"HITId": "H"}}

    spec = mturk.HitSpec(url="https://study.example/")
    mturk.create_hit(Recorder(), package, spec)
    mturk.create_hit(Recorder(), package, spec)
    mturk.create_hit(Recorder(), package, mturk.HitSpec(url="https://study.example/", batch="2"))
    assert seen[0] == seen[1] != seen[2] and len(seen[0]) <= 64
    with pytest.raises(ValueError, match="amount"):
        mturk.create_hit(Recorder(), package, mturk.HitSpec(url="https://study.example/", reward="1.505"))


def _participants(app):  # noqa: ANN001, ANN202
    """Three MTurk participants: completed (ASG1), unfinished (ASG2)."""
    done = Walker(app.test_client())
    done.enter()
    done.to_trials()
    done.answer_all(passing_catches(app, done.token))
    done.post("complete")
    half = Walker(app.test_client(), {**MTURK_QS, "workerId": "W2", "assignmentId": "ASG2"})
    half.enter()
    half.to_trials()
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as s:
        return s.scalar(select(Participant.completion_code).where(Participant.assignment_id == "ASG1"))


def _asg(aid: str, wid: str, code: str = "") -> dict:
    answer = ('<QuestionFormAnswers><Answer><QuestionIdentifier>completion_code</QuestionIdentifier>'
              f"<FreeText>{code}</FreeText></Answer></QuestionFormAnswers>")
    return {"AssignmentId": aid, "WorkerId": wid, "HITId": "H1", "AssignmentStatus": "Submitted",
            "Answer": answer, "SubmitTime": datetime(2026, 1, 1, tzinfo=timezone.utc)}


def test_approve_bonus_first_and_flag_unknown(mt, app):
    client, stub = mt
    code = _participants(app)
    assignments = [_asg("ASG1", "WORKER1", code), _asg("ASG2", "W2"), _asg("GHOST", "W3")]
    stub.add_response("list_assignments_for_hit", {"Assignments": assignments, "NumResults": 3},
                      {"HITId": "H1", "AssignmentStatuses": ["Submitted"], "MaxResults": 100})
    # only the completed, known assignment is paid: the bonus strictly before the approval
    stub.add_response("send_bonus", {}, {"WorkerId": "WORKER1", "AssignmentId": "ASG1", "BonusAmount": "0.50",
                                         "Reason": "thanks", "UniqueRequestToken": "bonus-ASG1"})
    stub.add_response("approve_assignment", {}, {"AssignmentId": "ASG1", "RequesterFeedback": ANY})
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as session:
        result = mturk.approve(client, session, "H1", bonus="0.50", reason="thanks")
        flagged = {a["AssignmentId"]: why for a, why in result.flagged}
        assert [a["AssignmentId"] for a in result.approvable] == ["ASG1"]
        assert flagged == {"ASG2": "submitted without completing the study on the server",
                           "GHOST": "unknown to the study database"}
        statuses = {p.assignment_id: Status(p.status) for p in session.query(Participant)}
        assert statuses == {"ASG1": Status.CREDITED, "ASG2": Status.STARTED}
        assert session.query(Participant).filter_by(assignment_id="ASG2").one().flagged.startswith("submitted without")


def test_reconcile_flags_a_wrong_code_and_never_rejects(mt, app):
    client, stub = mt  # no reject_assignment response is queued: any call would fail the test
    _participants(app)
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as session:
        result = mturk.reconcile(session, [_asg("ASG1", "WORKER1", "WRONG"), _asg("ASG1x", "WORKER1")])
        assert [why for _, why in result.flagged] == ["completion code differs from the server's",
                                                       "unknown to the study database"]
        assert Status(session.query(Participant).filter_by(assignment_id="ASG1").one().status) == Status.SUBMITTED


def test_bonus_status_expire(mt):
    client, stub = mt
    stub.add_response("send_bonus", {}, {"WorkerId": "W", "AssignmentId": "A", "BonusAmount": "1.00",
                                         "Reason": "r", "UniqueRequestToken": "bonus-A"})
    mturk.send_bonus(client, "W", "A", "1", "r")
    stub.add_response("get_hit", {"HIT": {"HITId": "H1", "HITStatus": "Assignable", "MaxAssignments": 5}}, {"HITId": "H1"})
    assert mturk.hit_status(client, "H1")["HITStatus"] == "Assignable"
    stub.add_response("update_expiration_for_hit", {}, {"HITId": "H1", "ExpireAt": datetime(2015, 1, 1, tzinfo=timezone.utc)})
    mturk.expire(client, "H1")
    with pytest.raises(ValueError, match="positive"):
        mturk.send_bonus(client, "W", "A", "-1", "r")


def test_prolific_url_and_codes(package_dir, capsys):
    assert prolific.study_url("https://s.example/") == (
        "https://s.example/?PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}")
    assert prolific_main([str(package_dir), "--url", "https://s.example"]) == 0
    out = capsys.readouterr().out
    assert "C0MPLETE" in out and "FA1LED" in out and "{{%PROLIFIC_PID%}}" in out


def _package_from_study_toml(package_dir, tmp_path, mturk_table: str):
    """A copy of the test package whose ``study.platforms`` is what the builder writes for a study
    file with this ``[platforms.mturk]`` table (parsed by the real study-file parser)."""
    import json
    import shutil

    from study.stimuli.study_file import load_study_config

    example = (Path(__file__).resolve().parents[1] / "examples" / "study.toml").read_text()
    head = example.split("[platforms.prolific]")[0]
    toml = tmp_path / "study.toml"
    toml.write_text(head + mturk_table)
    platforms = load_study_config(toml).platforms.to_manifest()
    pkg = tmp_path / "pkg"
    shutil.copytree(package_dir, pkg, ignore=shutil.ignore_patterns("instance"))
    manifest = json.loads((pkg / "manifest.json").read_text())
    manifest["study"]["platforms"] = platforms
    (pkg / "manifest.json").write_text(json.dumps(manifest))
    return pkg


MTURK_TABLE = """[platforms.mturk]
reward = "1.50"
title = "Compare two animated characters (about 10 minutes)"
description = "Two short animations per page."
keywords = "animation, faces"
assignments = 30
duration_minutes = 45
lifetime_hours = 24
auto_approval_hours = 48
[platforms.mturk.qualifications]
approval_rate = 95
locale = "US"
"""


@pytest.mark.parametrize(("flags", "max_assignments", "duration_s"),
                         [((), 30, 45 * 60), (("--max-assignments", "5", "--duration-minutes", "20"), 5, 20 * 60)])
def test_create_reads_every_mturk_key_of_the_study_file(mt, package_dir, tmp_path, monkeypatch, capsys,
                                                         flags, max_assignments, duration_s):
    """``assignments = 30`` (and every other documented key) in the study TOML reaches create_hit;
    a flag overrides the file."""
    client, stub = mt
    pkg = _package_from_study_toml(package_dir, tmp_path, MTURK_TABLE)
    expected = {
        "MaxAssignments": max_assignments, "LifetimeInSeconds": 24 * 3600,
        "AssignmentDurationInSeconds": duration_s, "AutoApprovalDelayInSeconds": 48 * 3600,
        "Reward": "1.50", "Title": "Compare two animated characters (about 10 minutes)",
        "Keywords": "animation, faces", "Description": "Two short animations per page.",
        "Question": mturk.external_question_xml("https://study.example/"),
        "QualificationRequirements": mturk.qualification_requirements({"approval_rate": 95, "locale": "US"}),
        "UniqueRequestToken": ANY, "RequesterAnnotation": ANY,
    }
    stub.add_response("create_hit", {"HIT": {"HITId": "H30", "HITGroupId": "G30"}}, expected)
    monkeypatch.setattr(mturk, "make_client", lambda live=False, **kw: client)
    assert mturk_main(["create", str(pkg), "--url", "https://study.example/", *flags]) == 0
    assert "created HIT H30" in capsys.readouterr().out


def test_create_defaults_without_mturk_settings(mt, package_dir, tmp_path):
    client, stub = mt
    pkg = _package_from_study_toml(package_dir, tmp_path, '[platforms.mturk]\nreward = "2.00"\n')
    from study.server.served_study import load_package

    request = mturk.hit_request(load_package(pkg), mturk.HitSpec(url="https://study.example/"))
    assert (request["MaxAssignments"], request["LifetimeInSeconds"], request["AssignmentDurationInSeconds"],
            request["AutoApprovalDelayInSeconds"]) == (10, 72 * 3600, 3600, 72 * 3600)
    assert request["Reward"] == "2.00" and request["QualificationRequirements"] == []


def _problem_ended(app, worker: str, assignment: str) -> tuple[str, str]:  # noqa: ANN001
    """An MTurk participant who reported a problem on trial 1 (the package ends a session at 1
    report); returns the ended page's HTML and the participant's completion code."""
    w = Walker(app.test_client(), {**MTURK_QS, "workerId": worker, "assignmentId": assignment})
    w.enter()
    w.to_trials()
    resp = w.post("events", {"trial": 1, "type": "problem", "key": f"problem-{assignment}",
                             "data": {"reason": "video does not play"}})
    assert resp.status_code == 200 and resp.get_json()["ended"] is True
    page = w.client.get(f"/s/{w.token}/ended").get_data(as_text=True)
    from sqlalchemy import select
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as s:
        part = s.scalar(select(Participant).where(Participant.assignment_id == assignment))
        assert (Status(part.status), part.ended) == (Status.ENDED, "problems")
        return page, part.completion_code


def _answered(aid: str, wid: str, code: str, outcome: str) -> dict:
    asg = _asg(aid, wid, code)
    asg["Answer"] = asg["Answer"].replace("</QuestionFormAnswers>", (
        f"<Answer><QuestionIdentifier>outcome</QuestionIdentifier><FreeText>{outcome}</FreeText></Answer>"
        "</QuestionFormAnswers>"))
    return asg


def test_a_problem_ending_is_submitted_marked_and_paid_never_rejected(mt, package_dir, tmp_path, capsys):
    # issue 39: MTurk's counterpart of Prolific's problem_code
    import argparse
    import json
    import shutil

    from server_support import make_config

    from study.platforms.cli import _mturk_review
    from study.server import create_app

    pkg = tmp_path / "pkg"
    shutil.copytree(package_dir, pkg, ignore=shutil.ignore_patterns("instance"))
    manifest = json.loads((pkg / "manifest.json").read_text())
    manifest["study"]["presentation"]["end_after_problems"] = 1
    (pkg / "manifest.json").write_text(json.dumps(manifest))
    db = f"sqlite:///{tmp_path / 'db.sqlite3'}"
    app = create_app(make_config(pkg, db, tmp_path))
    page, code = _problem_ended(app, "WP", "ASGP")
    assert 'name="outcome" value="problem"' in page and code in page  # the HIT is submitted marked
    assert "you are paid in full" in page
    _, other = _problem_ended(app, "WQ", "ASGQ")
    client, stub = mt  # no reject_assignment response queued: a rejection would fail the test
    assignments = [_answered("ASGP", "WP", code, "problem"), _asg("ASGQ", "WQ", other)]  # ASGQ: no marker
    stub.add_response("list_assignments_for_hit", {"Assignments": assignments, "NumResults": 2},
                      {"HITId": "H1", "AssignmentStatuses": ["Submitted"], "MaxResults": 100})
    for aid in ("ASGP", "ASGQ"):  # the server's own record decides: both ended after a report
        stub.add_response("approve_assignment", {}, {"AssignmentId": aid, "RequesterFeedback": ANY})
    _mturk_review(client, argparse.Namespace(action="approve", db=db, package=None, hit_id="H1", study=None,
                                             bonus=None, reason="thanks"))
    out = capsys.readouterr().out
    assert "2 assignment(s) approved" in out and "FLAGGED" not in out
    assert "PROBLEM ASGP (worker WP): ended after problem reports, paid in full (never rejected)" in out
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as s:  # still ended: incomplete answers
        assert {Status(p.status) for p in s.query(Participant)} == {Status.ENDED}
    app.extensions["b2f_study_db.engine"].dispose()


def test_a_problem_marker_the_server_did_not_record_is_flagged(mt, app):
    code = _participants(app)  # ASG1 completed, ASG2 unfinished
    from sqlalchemy.orm import Session

    with Session(app.extensions["b2f_study_db.engine"]) as session:
        result = mturk.reconcile(session, [_answered("ASG2", "W2", "", "problem"),
                                           _answered("ASG1", "WORKER1", code, "completed")])
        assert [a["AssignmentId"] for a in result.approvable] == ["ASG1"] and result.problems == []
        assert [why for _, why in result.flagged] == [
            "submitted as ended after problem reports, which the server did not record"]
