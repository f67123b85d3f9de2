"""Participant exclusions: configurable rules applied in a declared order, with a flow table.

Every rule is evaluated on **all** recruited participants independently (so the full overlap is
known); a participant is excluded by the first rule in the declared order that they fail.
Rule specs are names with an optional parameter, e.g. ``"speeder:0.25"``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import pandas as pd

from analysis.remap import ensure_remapped

log = logging.getLogger(__name__)

DEFAULT_RULES: tuple[str, ...] = ("incomplete", "catch", "duplicate_worker")
#: the question a catch trial is judged on (the paper: "rated more realistic")
CATCH_QUESTION = "naturalness"
#: default fraction of the median total time below which a participant is a speeder
SPEEDER_FRACTION = 0.3


def _participants(data: pd.DataFrame) -> pd.Index:
    return pd.Index(data["participant"].unique(), name="participant")


def _incomplete(data: pd.DataFrame, param: float | None) -> set[str]:
    """Participants whose ``completed`` is false."""
    return set(data.loc[~data["completed"].astype(bool), "participant"])


def _catch_rows(data: pd.DataFrame) -> pd.DataFrame:
    rows = data[(data["kind"] == "catch") & (data["question"] == CATCH_QUESTION)]
    return ensure_remapped(rows)


def _catch(data: pd.DataFrame, param: float | None) -> set[str]:
    """The paper's rule: the step-motion (baseline) side rated more natural, slightly or
    strongly, in any catch trial (``method_side`` is the fully animated side there)."""
    rows = _catch_rows(data)
    return set(rows.loc[rows["score"] < 0, "participant"])


def _catch_no_difference(data: pd.DataFrame, param: float | None) -> set[str]:
    """Optional stricter catch rule: "no difference" on naturalness in any catch trial."""
    rows = _catch_rows(data)
    return set(rows.loc[rows["score"] == 0, "participant"])


def _instructed(data: pd.DataFrame, param: float | None) -> set[str]:
    """Instructed-response checks: any ``kind == "instructed"`` answer that differs from the
    optional ``expected`` column (rows without an expected value are not judged)."""
    if "expected" not in data.columns:
        return set()
    rows = data[(data["kind"] == "instructed") & data["expected"].notna()]
    return set(rows.loc[rows["response"] != rows["expected"], "participant"])


def _duplicate_worker(data: pd.DataFrame, param: float | None) -> set[str]:
    """Same ``worker_hash`` in more than one participation: all but the earliest (by first
    ``answered_at``; ties broken by participant id) fail, whatever the other rules say."""
    known = data[data["worker_hash"].notna()]
    first = known.groupby(["worker_hash", "participant"])["answered_at"].min().reset_index()
    first = first.sort_values(["worker_hash", "answered_at", "participant"])
    return set(first.loc[first.duplicated("worker_hash", keep="first"), "participant"])


def _trial_times(data: pd.DataFrame) -> pd.Series:
    """Total time per participant: the sum over trials of the slowest answer's ``rt_ms``."""
    per_trial = data.groupby(["participant", "trial"])["rt_ms"].max()
    return per_trial.groupby(level="participant").sum(min_count=1)


def _speeder(data: pd.DataFrame, param: float | None) -> set[str]:
    """Total time below ``param`` (default 0.3) times the median total time of all participants."""
    fraction = SPEEDER_FRACTION if param is None else param
    if not 0 < fraction < 1:
        raise ValueError(f"speeder fraction must be in (0, 1), got {fraction}")
    totals = _trial_times(data).dropna()
    if totals.empty:
        log.warning("speeder rule: no rt_ms values, nobody judged")
        return set()
    return set(totals.index[totals < fraction * totals.median()])


def _early(data: pd.DataFrame, param: float | None) -> set[str]:
    """Any answer given before the video's first full viewing ended (``rt_ms < 0``) or without
    the video ever playing (``plays == 0``)."""
    early = (data["rt_ms"] < 0).fillna(False) | (data["plays"] == 0).fillna(False)
    return set(data.loc[early, "participant"])


def _straight_line(data: pd.DataFrame, param: float | None) -> set[str]:
    """The same A/B button on every main answer (at least ``param``, default 4, answers)."""
    minimum = 4 if param is None else int(param)
    main = data[data["kind"] == "main"]
    stats = main.groupby("participant")["response"].agg(["nunique", "size"])
    return set(stats.index[(stats["nunique"] == 1) & (stats["size"] >= minimum)])


def _server_timing(data: pd.DataFrame, param: float | None) -> set[str]:
    """The server's own clock says the trials were answered faster than their videos play
    (``timing_flag`` true; docs/participant_api.md, "Server-side timing evidence"). Participants
    not judged (``timing_flag`` empty: an older server) pass."""
    if "timing_flag" not in data.columns:
        log.warning("server_timing rule: no timing_flag column, nobody judged")
        return set()
    flagged = data["timing_flag"].astype("boolean").fillna(False).astype(bool)
    return set(data.loc[flagged, "participant"])


#: one-line descriptions used in the report's methods text
DESCRIPTIONS: dict[str, str] = {
    "incomplete": "did not finish all trials",
    "catch": "rated the step-motion side more natural (slightly or strongly) in any catch trial",
    "catch_no_difference": "answered \"no difference\" on naturalness in any catch trial",
    "instructed": "gave a different answer than instructed in an instructed-response trial",
    "duplicate_worker": "the same worker (salted hash) in an earlier participation; the earliest "
                        "participation is kept",
    "speeder": "total answering time below {param} of the median",
    "early": "answered before the video's first full viewing ended, or without playing it",
    "straight_line": "the same button on every main answer (at least {param} answers)",
    "server_timing": "answered faster than the videos could have been watched, by the server's "
                     "receipt times",
}
_DEFAULT_PARAMS = {"speeder": SPEEDER_FRACTION, "straight_line": 4}


def describe_rule(spec: str) -> str:
    """A one-line description of a rule spec, e.g. ``"speeder:0.25"``."""
    name, param = parse_rule(spec)
    param = _DEFAULT_PARAMS.get(name) if param is None else param
    value = f"{param:g}" if isinstance(param, (int, float)) else ""
    return DESCRIPTIONS[name].format(param=value)


RULES: dict[str, Callable[[pd.DataFrame, float | None], set[str]]] = {
    "incomplete": _incomplete,
    "catch": _catch,
    "catch_no_difference": _catch_no_difference,
    "instructed": _instructed,
    "duplicate_worker": _duplicate_worker,
    "speeder": _speeder,
    "early": _early,
    "straight_line": _straight_line,
    "server_timing": _server_timing,
}


def parse_rule(spec: str) -> tuple[str, float | None]:
    """``"speeder:0.25"`` -> ``("speeder", 0.25)``; ``"catch"`` -> ``("catch", None)``."""
    name, _, value = spec.partition(":")
    name = name.strip()
    if name not in RULES:
        raise ValueError(f"unknown exclusion rule {name!r}; known: {', '.join(RULES)}")
    if not value:
        return name, None
    try:
        return name, float(value)
    except ValueError:
        raise ValueError(f"exclusion rule {spec!r}: parameter {value!r} is not a number") from None


@dataclass
class Exclusions:
    """Result of :func:`apply_exclusions`.

    Attributes
    ----------
    retained : the answers of retained participants (all columns of the input).
    exclusions : one row per excluded participant: ``participant, rule`` (the first failing rule
        in the declared order), ``all_rules`` (every failed rule, ``;``-separated).
    failures : participant x rule boolean table (all recruited participants, all rules).
    flow : the participant-flow table, see :func:`flow_table`.
    overlap : one row per combination of failed rules: ``rules, n``.
    rules : the rule specs in their declared order.
    flow_by_experiment : :func:`flow_table` per experiment (participants with a main answer in
        it), with an ``experiment`` column first.
    """

    retained: pd.DataFrame
    exclusions: pd.DataFrame
    failures: pd.DataFrame
    flow: pd.DataFrame
    overlap: pd.DataFrame
    rules: tuple[str, ...]
    flow_by_experiment: pd.DataFrame


def flow_table(failures: pd.DataFrame) -> pd.DataFrame:
    """Participant flow from a participant x rule boolean table (columns in declared order).

    Returns
    -------
    DataFrame with columns ``step, failed, excluded, remaining``: a ``recruited`` row, one row
    per rule (``failed``: participants failing it at all; ``excluded``: participants for whom it
    is the first failing rule; ``remaining``: after this step), a ``retained`` row.
    """
    rows = [{"step": "recruited", "failed": pd.NA, "excluded": pd.NA,
             "remaining": len(failures)}]
    already = pd.Series(False, index=failures.index)
    for rule in failures.columns:
        new = failures[rule] & ~already
        already |= failures[rule]
        rows.append({"step": rule, "failed": int(failures[rule].sum()),
                     "excluded": int(new.sum()), "remaining": int((~already).sum())})
    rows.append({"step": "retained", "failed": pd.NA, "excluded": int(already.sum()),
                 "remaining": int((~already).sum())})
    out = pd.DataFrame(rows)
    for col in ("failed", "excluded", "remaining"):
        out[col] = out[col].astype("Int64")
    return out


def apply_exclusions(data: pd.DataFrame, rules: Sequence[str] = DEFAULT_RULES) -> Exclusions:
    """Apply exclusion rules in the declared order.

    Parameters
    ----------
    data : validated responses (all rows, catch trials included).
    rules : rule specs in order, from :data:`RULES`: ``incomplete``, ``catch``,
        ``catch_no_difference``, ``instructed``, ``duplicate_worker``, ``speeder[:fraction]``,
        ``early``, ``straight_line[:min_answers]``, ``server_timing`` (not in the default set).

    Returns
    -------
    :class:`Exclusions`.
    """
    parsed = [parse_rule(spec) for spec in rules]
    names = [name for name, _ in parsed]
    if len(set(names)) != len(names):
        raise ValueError(f"exclusion rules given twice: {', '.join(rules)}")
    participants = _participants(data)
    failures = pd.DataFrame(False, index=participants, columns=names)
    for name, param in parsed:
        failed = RULES[name](data, param)
        failures[name] = participants.isin(sorted(failed))
        log.info("exclusion rule %s: %d of %d participants fail", name, len(failed),
                 len(participants))
    failed_rules = {pid: [rule for rule in names if failures.at[pid, rule]]
                    for pid in participants}
    exclusions = pd.DataFrame(
        [{"participant": pid, "rule": failed[0], "all_rules": ";".join(failed)}
         for pid, failed in failed_rules.items() if failed],
        columns=["participant", "rule", "all_rules"])
    patterns = pd.Series(["+".join(f) or "(none)" for f in failed_rules.values()], dtype=object)
    overlap = patterns.value_counts(sort=True).rename_axis("rules").reset_index(name="n")
    retained = data[~data["participant"].isin(exclusions["participant"])].reset_index(drop=True)
    main = data[data["kind"] == "main"]
    by_experiment = [
        flow_table(failures.loc[pd.Index(group["participant"].unique())]).assign(
            experiment=experiment)
        for experiment, group in main.groupby("experiment", sort=False)]
    flow_by_experiment = (pd.concat(by_experiment, ignore_index=True) if by_experiment
                          else flow_table(failures.iloc[:0]).assign(experiment=None))
    flow_by_experiment = flow_by_experiment[["experiment", "step", "failed", "excluded",
                                             "remaining"]]
    return Exclusions(retained=retained, exclusions=exclusions, failures=failures,
                      flow=flow_table(failures), overlap=overlap, rules=tuple(rules),
                      flow_by_experiment=flow_by_experiment)
