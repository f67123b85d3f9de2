"""Exclusion rules on hand-built participants; every expected set is worked out by hand below."""

from __future__ import annotations

import pandas as pd
import pytest

from analysis.exclude import apply_exclusions, describe_rule, parse_rule
from analysis.schema import validate_responses
from analysis.simulate import build_responses


def _participant(pid, catches, *, mains=(("A", "strongly_a"), ("B", "slightly_b")),
                 completed=True, worker=None, start="2026-01-01T10:00:00Z", rt_ms=1000.0,
                 plays=1):
    """Main trials (side, naturalness answer) then catch trials (side, naturalness, engagement).

    In a catch trial ``method_side`` is the fully animated side; the other side is step motion.
    """
    t0 = pd.Timestamp(start)
    rows, trial = [], 0
    for side, response in mains:
        trial += 1
        rows.append({"participant": pid, "trial": trial, "method_side": side,
                     "question": "naturalness", "response": response})
    for side, nat, eng in catches:
        trial += 1
        for question, response in (("naturalness", nat), ("engagement", eng)):
            rows.append({"participant": pid, "trial": trial, "kind": "catch",
                         "method_side": side, "question": question, "response": response,
                         "clip": "catch_1"})
    for i, r in enumerate(rows):
        r.update(completed=completed, worker_hash=worker or f"w-{pid}", rt_ms=rt_ms, plays=plays,
                 answered_at=(t0 + pd.Timedelta(seconds=10 * i)).isoformat())
    return rows


def _study() -> pd.DataFrame:
    rows = []
    # passes everything: animated side favoured on both sides
    rows += _participant("ok1", [("A", "strongly_a", "slightly_a"), ("B", "strongly_b", "no_difference")])
    # step motion on side B rated slightly more natural -> catch fails (method on A, answer B)
    rows += _participant("catchA", [("A", "slightly_b", "strongly_a")])
    # step motion on side A rated strongly more natural -> catch fails (method on B, answer A)
    rows += _participant("catchB", [("B", "strongly_a", "strongly_b")])
    # animated side B favoured on naturalness; step favoured on engagement only -> passes
    rows += _participant("catchOkB", [("B", "slightly_b", "strongly_a")])
    # "no difference" on naturalness: passes the paper's rule, fails catch_no_difference
    rows += _participant("nd", [("A", "no_difference", "strongly_a")])
    # did not finish, and failed the catch: overlap incomplete+catch, counted under incomplete
    rows += _participant("inc", [("A", "strongly_b", "strongly_b")], completed=False)
    # same worker twice: dup2 started earlier (09:00) than dup1 (10:00) -> dup1 is the duplicate
    rows += _participant("dup1", [("A", "strongly_a", "strongly_a")], worker="w9")
    rows += _participant("dup2", [("A", "strongly_a", "strongly_a")], worker="w9",
                         start="2026-01-01T09:00:00Z")
    return validate_responses(build_responses(rows))


def test_default_rules_flow_and_first_failing_rule():
    ex = apply_exclusions(_study())
    # by hand: incomplete {inc}; catch {catchA, catchB, inc}; duplicate_worker {dup1}
    assert ex.failures.index[ex.failures["incomplete"]].tolist() == ["inc"]
    assert sorted(ex.failures.index[ex.failures["catch"]]) == ["catchA", "catchB", "inc"]
    assert ex.failures.index[ex.failures["duplicate_worker"]].tolist() == ["dup1"]
    by_rule = dict(zip(ex.exclusions["participant"], ex.exclusions["rule"], strict=True))
    assert by_rule == {"inc": "incomplete", "catchA": "catch", "catchB": "catch",
                       "dup1": "duplicate_worker"}
    assert ex.exclusions.set_index("participant").loc["inc", "all_rules"] == "incomplete;catch"
    flow = ex.flow.set_index("step")
    # recruited 8 -> incomplete removes 1 -> catch fails 3, removes 2 new -> duplicate removes 1
    assert flow.loc["recruited", "remaining"] == 8
    assert flow.loc["incomplete", ["failed", "excluded", "remaining"]].tolist() == [1, 1, 7]
    assert flow.loc["catch", ["failed", "excluded", "remaining"]].tolist() == [3, 2, 5]
    assert flow.loc["duplicate_worker", ["failed", "excluded", "remaining"]].tolist() == [1, 1, 4]
    assert flow.loc["retained", ["excluded", "remaining"]].tolist() == [4, 4]
    assert sorted(ex.retained["participant"].unique()) == ["catchOkB", "dup2", "nd", "ok1"]
    overlap = dict(zip(ex.overlap["rules"], ex.overlap["n"], strict=True))
    assert overlap == {"(none)": 4, "catch": 2, "incomplete+catch": 1, "duplicate_worker": 1}


def test_rule_order_decides_the_first_failing_rule():
    ex = apply_exclusions(_study(), ["catch", "incomplete"])
    assert ex.exclusions.set_index("participant").loc["inc", "rule"] == "catch"
    flow = ex.flow.set_index("step")
    assert flow.loc["incomplete", ["failed", "excluded"]].tolist() == [1, 0]


def test_optional_catch_no_difference():
    ex = apply_exclusions(_study(), ["catch", "catch_no_difference"])
    assert ex.failures.index[ex.failures["catch_no_difference"]].tolist() == ["nd"]


def test_no_rules_keeps_everyone():
    ex = apply_exclusions(_study(), [])
    assert ex.exclusions.empty and ex.flow["remaining"].iloc[-1] == 8


def test_speeder_early_and_straight_line():
    rows = []
    # totals per participant = sum over trials of the slowest answer's rt_ms (3 trials here):
    # slow1 3 * 2000 = 6000, slow2 6000, slow3 6000, fast 3 * 500 = 1500; median 6000
    for pid in ("slow1", "slow2", "slow3"):
        rows += _participant(pid, [("A", "strongly_a", "strongly_a")], rt_ms=2000.0)
    rows += _participant("fast", [("A", "strongly_a", "strongly_a")], rt_ms=500.0)
    # answered before the video ended (negative rt_ms)
    rows += _participant("early", [("A", "strongly_a", "strongly_a")], rt_ms=-200.0)
    # never played the video
    rows += _participant("noplay", [("A", "strongly_a", "strongly_a")], rt_ms=2000.0, plays=0)
    # the same button on all 4 main answers
    rows += _participant("same", [("A", "strongly_a", "strongly_a")], rt_ms=2000.0,
                         mains=[("A", "slightly_a")] * 2 + [("B", "slightly_a")] * 2)
    data = validate_responses(build_responses(rows))
    # median of [6000]*5 + [1500, -600] = 6000; 0.3 * 6000 = 1800 -> fast (1500), early (-600)
    ex = apply_exclusions(data, ["speeder", "early", "straight_line"])
    assert sorted(ex.failures.index[ex.failures["speeder"]]) == ["early", "fast"]
    assert sorted(ex.failures.index[ex.failures["early"]]) == ["early", "noplay"]
    assert ex.failures.index[ex.failures["straight_line"]].tolist() == ["same"]
    # a fraction of 0.2 (threshold 1200) no longer catches "fast"
    ex = apply_exclusions(data, ["speeder:0.2"])
    assert ex.failures.index[ex.failures["speeder"]].tolist() == ["early"]  # columns: names


def test_instructed_rule_uses_expected_column():
    rows = _participant("good", []) + _participant("bad", [])
    rows += [{"participant": p, "trial": 9, "kind": "instructed", "method_side": "A",
              "question": "naturalness", "response": r, "expected": "strongly_b",
              "completed": True, "worker_hash": f"w-{p}"}
             for p, r in (("good", "strongly_b"), ("bad", "no_difference"))]
    ex = apply_exclusions(validate_responses(build_responses(rows)), ["instructed"])
    assert ex.exclusions["participant"].tolist() == ["bad"]


def test_rule_specs():
    assert parse_rule("speeder:0.25") == ("speeder", 0.25)
    assert describe_rule("speeder:0.25") == "total answering time below 0.25 of the median"
    with pytest.raises(ValueError, match="unknown exclusion rule 'fast'"):
        parse_rule("fast")
    with pytest.raises(ValueError, match="not a number"):
        parse_rule("speeder:quick")
    with pytest.raises(ValueError, match=r"speeder fraction must be in \(0, 1\)"):
        apply_exclusions(_study(), ["speeder:2"])


def test_flow_by_experiment():
    data = _study()
    # move ok1 and catchA into a second experiment
    moved = data["participant"].isin(["ok1", "catchA"]) & (data["kind"] == "main")
    data.loc[moved, "experiment"] = "misaligned"
    flow = apply_exclusions(data).flow_by_experiment
    mis = flow[flow["experiment"] == "misaligned"].set_index("step")
    assert mis.loc["recruited", "remaining"] == 2
    assert mis.loc["catch", ["failed", "excluded", "remaining"]].tolist() == [1, 1, 1]
    static = flow[flow["experiment"] == "static"].set_index("step")
    # the other six: inc (incomplete), catchB (catch), dup1 (duplicate) -> 3 retained
    assert static.loc["recruited", "remaining"] == 6
    assert static.loc["retained", ["excluded", "remaining"]].tolist() == [3, 3]
