"""Least-filled assignment under a burst of simultaneous starts, on SQLite and PostgreSQL, and the
export of what the server holds (``b2f study export``)."""

from __future__ import annotations

import csv
import threading
from collections import Counter
from datetime import timedelta, timezone

from server_support import MTURK_QS, Walker, passing_catches
from sqlalchemy import select
from sqlalchemy.orm import Session

from study.server.cli import export_main
from study.server.export import COLUMNS, worker_hash
from study.server.models import Participant

pytest_plugins = ("server_fixtures",)


def test_burst_of_starts_stays_balanced(app):
    n = 24
    barrier = threading.Barrier(n)
    errors: list[BaseException] = []

    def enter(i: int) -> None:
        try:
            client = app.test_client()
            barrier.wait()
            resp = client.get("/", query_string={**MTURK_QS, "workerId": f"W{i}", "assignmentId": f"A{i}"})
            assert resp.status_code == 302, resp.get_data(as_text=True)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=enter, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors[:3]
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        counts = Counter(s.scalars(select(Participant.experiment)))
    assert counts == {"static": n // 2, "misaligned": n // 2}


def test_abandoned_sessions_stop_filling_after_the_timeout(app):
    Walker(app.test_client(), {**MTURK_QS, "workerId": "W1", "assignmentId": "A1"}).enter()  # -> static
    with Session(app.extensions["b2f_study_db.engine"]) as s:  # W1 abandoned two hours ago
        p = s.scalars(select(Participant)).one()
        p.started_at = p.started_at - timedelta(hours=2)
        s.commit()
    Walker(app.test_client(), {**MTURK_QS, "workerId": "W2", "assignmentId": "A2"}).enter()
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        got = dict(s.execute(select(Participant.assignment_id, Participant.experiment)).all())
    # W1 never passed the device check: its slot was held for CHECK_TIMEOUT_S only, so the tie goes to the first experiment
    assert got == {"A1": "static", "A2": "static"}


def test_free_slots_in_the_database_follow_the_rule_over_every_row(app):
    # the slot query's free condition (assignment.free_slot_clause) is the negation of
    # assignment.counts_toward_fill, for every status and both sides of the timeouts
    from sqlalchemy.orm import aliased

    from study.server.assignment import counts_toward_fill, free_slot_clause
    from study.server.lifecycle import Status
    from study.server.models import Slot

    for i in range(10):
        Walker(app.test_client(), {**MTURK_QS, "workerId": f"F{i}", "assignmentId": f"F{i}"}).enter()
    timeout, check = timedelta(hours=1), timedelta(minutes=10)
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        people = s.scalars(select(Participant).order_by(Participant.id)).all()
        statuses = [Status.DECLINED, Status.REFUSED, Status.ALLOCATED, Status.ALLOCATED, Status.CHECKED,
                    Status.STARTED, Status.COMPLETED, Status.SUBMITTED, Status.CREDITED, Status.STARTED]
        ages = [timedelta(0), timedelta(hours=3), timedelta(minutes=5), timedelta(minutes=30),
                timedelta(minutes=59), timedelta(hours=2), timedelta(hours=5), timedelta(0), timedelta(days=2),
                timedelta(minutes=1)]
        for p, st, age in zip(people, statuses, ages, strict=True):
            p.status, p.started_at = int(st), p.started_at - age
        s.commit()
        now = max(p.started_at for p in people) + timedelta(seconds=1)
        now = now if now.tzinfo else now.replace(tzinfo=timezone.utc)
        holder = aliased(Participant)
        free = set(s.scalars(select(Slot.participant_id).outerjoin(holder, holder.id == Slot.participant_id)
                             .where(free_slot_clause(Slot, holder)),
                             {"cutoff": now - timeout, "check_cutoff": now - check})) - {None}  # unheld slots
        expected = {p.id for p in people if not counts_toward_fill(
            Status(p.status), p.started_at if p.started_at.tzinfo else p.started_at.replace(tzinfo=now.tzinfo),
            now, timeout, check)}
    assert free == expected
    assert len(people) - len(expected) == 6  # 3 finished + ALLOCATED 5 min, CHECKED 59 min, STARTED 1 min


def test_freed_slots_are_taken_first_and_experiments_stay_balanced(app):
    from study.server.models import Slot

    for i in range(6):
        Walker(app.test_client(), {**MTURK_QS, "workerId": f"G{i}", "assignmentId": f"G{i}"}).enter()
    with Session(app.extensions["b2f_study_db.engine"]) as s:  # G1 (misaligned) abandoned long ago
        p = s.scalar(select(Participant).where(Participant.assignment_id == "G1"))
        assert p.experiment == "misaligned"
        p.started_at = p.started_at - timedelta(hours=2)
        s.commit()
    Walker(app.test_client(), {**MTURK_QS, "workerId": "G6", "assignmentId": "G6"}).enter()
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        got = dict(s.execute(select(Participant.assignment_id, Participant.experiment)).all())
        slots = s.execute(select(Slot.seq, Slot.experiment, Slot.participant_id).order_by(Slot.seq)).all()
    assert got["G6"] == "misaligned"  # G1's slot, not a later one
    assert [(seq, e) for seq, e, _ in slots] == [(i, ("static", "misaligned")[i % 2]) for i in range(32)]  # 16 rounds
    held = [pid for _seq, _e, pid in slots if pid is not None]
    assert len(held) == len(set(held)) == 6 and [pid is not None for *_x, pid in slots[:6]] == [True] * 6


def test_a_completed_participants_slot_is_closed_and_skipped(app):
    from study.server.models import Slot

    done = Walker(app.test_client(), {**MTURK_QS, "workerId": "H0", "assignmentId": "H0"})
    done.enter()
    done.to_trials()
    done.answer_all(passing_catches(app, done.token))
    assert done.post("complete").status_code == 200
    Walker(app.test_client(), {**MTURK_QS, "workerId": "H1", "assignmentId": "H1"}).enter()
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        rows = s.execute(select(Slot.seq, Slot.closed, Participant.assignment_id)
                         .join(Participant, Participant.id == Slot.participant_id).order_by(Slot.seq)).all()
    assert [(seq, closed, aid) for seq, closed, aid in rows] == [(0, True, "H0"), (1, False, "H1")]


def test_export_holds_exactly_the_answers(app, db_url, tmp_path):
    done = Walker(app.test_client())
    done.enter()
    done.to_trials()
    given = passing_catches(app, done.token, main="slightly_b")
    done.answer_all(given)
    done.post("complete")
    half = Walker(app.test_client(), {**MTURK_QS, "workerId": "W2", "assignmentId": "A2"})
    half.enter()
    half.to_trials()
    half.answer_all("no_difference", upto=2)
    out = tmp_path / "responses.csv"
    assert export_main(["--db", db_url, "--out", str(out)]) == 0
    with out.open() as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames) == COLUMNS
    assert len(rows) == 30 + 6
    mine = [r for r in rows if r["completed"] == "true"]
    assert len(mine) == 30 and {r["completed"] for r in rows} == {"true", "false"}
    assert all(r["response"] == given(int(r["trial"])) for r in mine)
    assert len({(r["participant"], r["trial"], r["question"]) for r in rows}) == len(rows)
    assert {"main", "catch"} <= {r["kind"] for r in mine} <= {"main", "catch", "instructed"} and {r["platform"] for r in rows} == {"mturk"}
    with Session(app.extensions["b2f_study_db.engine"]) as s:
        from study.server.db import worker_hash_salt

        salt = worker_hash_salt(s)
    assert {r["worker_hash"] for r in mine} == {worker_hash(salt, "mturk", "WORKER1")}
    assert not any("WORKER1" in v for r in rows for v in r.values())
    plan = {t["position"]: t for t in __import__("server_support").plan_of(app, done.token)}
    for r in mine:
        t = plan[int(r["trial"])]
        assert (r["stimulus"], r["clip"], r["method_side"], r["baseline"]) == (
            t["stimulus"], t["clip"], t["method_side"], t["baseline"])
        assert r["plays"] == "1" and r["answered_at"].endswith("+00:00")
