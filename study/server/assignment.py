"""Least-filled experiment assignment (psiTurk's ``get_random_condition`` with a timeout).

These pure functions decide and are tested without Flask or a database. The caller,
:func:`study.server.enrol.enrol`, runs them inside the transaction that allocates a participant;
it first takes the study's lock row (an UPDATE of one ``study_lock`` row: a row lock on PostgreSQL,
the write lock on SQLite), so concurrent starts are serialized and a burst stays balanced.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from datetime import datetime, timedelta

from .lifecycle import Status


def counts_toward_fill(status: Status, started_at: datetime, now: datetime,
                       timeout: timedelta, check_timeout: timedelta | None = None) -> bool:
    """A participant fills a slot when finished, or when in progress and started within ``timeout``;
    one that has not passed the device check yet (``ALLOCATED``) only within ``check_timeout``."""
    status = Status(status)
    if status >= Status.COMPLETED:
        return True
    if status < Status.ALLOCATED:
        return False
    if status == Status.ALLOCATED and check_timeout is not None:
        timeout = min(timeout, check_timeout)
    return now - started_at <= timeout


def fill_counts(experiments: Sequence[str], rows: Iterable[tuple[str, Status, datetime]],
                now: datetime, timeout: timedelta, check_timeout: timedelta | None = None) -> dict[str, int]:
    """Count the participants filling each experiment from ``(experiment, status, started_at)`` rows."""
    counts = {name: 0 for name in experiments}
    for name, status, started_at in rows:
        if name in counts and counts_toward_fill(status, started_at, now, timeout, check_timeout):
            counts[name] += 1
    return counts


def least_filled(experiments: Sequence[str], counts: Mapping[str, int]) -> str:
    """The experiment with the fewest participants; ties go to the first in manifest order."""
    if not experiments:
        raise ValueError("no experiments to assign")
    return min(experiments, key=lambda name: (counts.get(name, 0), experiments.index(name)))
