"""Response schema validation and loading (CSV, DataFrame, SQLite through SQLAlchemy)."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest
import sqlalchemy as sa

from analysis.load import load_responses
from analysis.schema import COLUMNS, ResponseSchemaError, validate_responses
from analysis.simulate import build_responses


def _rows() -> pd.DataFrame:
    return build_responses([
        {"participant": "p1", "trial": 1, "question": "naturalness", "response": "strongly_a",
         "method_side": "A"},
        {"participant": "p1", "trial": 1, "question": "engagement", "response": "slightly_b",
         "method_side": "A"},
        {"participant": "p1", "trial": 2, "question": "naturalness", "response": "no_difference",
         "method_side": "B", "kind": "catch", "experiment": ""},
        {"participant": "p2", "trial": 1, "question": "naturalness", "response": "strongly_b",
         "method_side": "B", "rt_ms": "", "answered_at": "2026-01-01T02:00:00+02:00"},
    ])


def test_valid_table_is_typed():
    out = validate_responses(_rows().astype(str))  # all strings, as read from a CSV
    assert list(out.columns[: len(COLUMNS)]) == list(COLUMNS)
    assert out["trial"].tolist() == [1, 1, 2, 1]
    assert out["completed"].dtype == bool and out["completed"].all()
    assert out["rt_ms"].isna().tolist() == [False, False, False, True]  # "" = unknown
    # "+02:00" is converted to UTC: 02:00+02:00 = 00:00Z
    assert out.loc[3, "answered_at"] == pd.Timestamp("2026-01-01T00:00:00Z")
    assert out.loc[2, "experiment"] is None  # catch trials may be shared by all experiments


def test_missing_column_is_named():
    with pytest.raises(ResponseSchemaError, match=r"column 'response': missing column") as err:
        validate_responses(_rows().drop(columns=["response"]), source="x.csv")
    assert str(err.value).startswith("x.csv: ")
    assert isinstance(err.value, ValueError)


@pytest.mark.parametrize(("column", "value", "message"), [
    ("response", "maybe", r"row 2 \(CSV line 4\), column 'response': unknown value 'maybe'"),
    ("method_side", "C", r"row 2 \(CSV line 4\), column 'method_side': unknown value 'C'"),
    ("kind", "practice", r"row 2 \(CSV line 4\), column 'kind': unknown value 'practice'"),
    ("platform", "amazon", r"row 2 \(CSV line 4\), column 'platform': unknown value"),
    ("trial", "two", r"row 2 \(CSV line 4\), column 'trial': not a number: 'two'"),
    ("trial", "0", r"row 2 \(CSV line 4\), column 'trial': '0' is below 1"),
    ("plays", "1.5", r"row 2 \(CSV line 4\), column 'plays': not an integer"),
    ("completed", "perhaps", r"row 2 \(CSV line 4\), column 'completed': not a boolean"),
    ("answered_at", "yesterday", r"row 2 \(CSV line 4\), column 'answered_at': not an ISO 8601"),
    ("question", " ", r"row 2 \(CSV line 4\), column 'question': empty value"),
])
def test_bad_value_names_row_and_column(column, value, message):
    df = _rows().astype(str)
    df.loc[2, column] = value
    with pytest.raises(ResponseSchemaError, match=message) as err:
        validate_responses(df)
    assert any(p.row == 2 and p.column == column for p in err.value.problems)


def test_duplicate_answer_names_both_rows():
    df = _rows()
    df.loc[1, "question"] = "naturalness"  # now rows 0 and 1 are p1 / trial 1 / naturalness
    with pytest.raises(ResponseSchemaError,
                       match=r"row 1 .*column 'participant/trial/question': duplicate of row 0"):
        validate_responses(df)


def test_participant_level_columns_must_agree():
    df = _rows()
    df.loc[1, "worker_hash"] = "someone-else"
    with pytest.raises(ResponseSchemaError, match=r"row 1 .*'worker_hash': participant 'p1'"):
        validate_responses(df)


def test_main_trial_needs_an_experiment():
    df = _rows()
    df.loc[0, "experiment"] = ""
    with pytest.raises(ResponseSchemaError, match=r"row 0 .*'experiment': empty value in a main"):
        validate_responses(df)


def test_many_problems_are_summarised_in_one_line():
    df = _rows().astype(str)
    df["response"] = "x"
    with pytest.raises(ResponseSchemaError) as err:
        validate_responses(df)
    assert len(err.value.problems) == 4
    assert "\n" not in str(err.value)


def test_load_csv_and_missing_file(tmp_path):
    path = tmp_path / "responses.csv"
    _rows().to_csv(path, index=False)
    out = load_responses(path)
    assert len(out) == 4 and out["response"].tolist()[0] == "strongly_a"
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        load_responses(tmp_path / "nope.csv")
    bad = _rows().drop(columns=["plays"])
    bad.to_csv(path, index=False)
    with pytest.raises(ValueError, match=r"responses.csv: invalid responses: column 'plays'"):
        load_responses(path)


def test_load_sqlite_table_and_query(tmp_path):
    url = f"sqlite:///{tmp_path / 'study.db'}"
    engine = sa.create_engine(url)
    typed = validate_responses(_rows())
    typed.assign(answered_at=typed["answered_at"].astype(str)).to_sql("responses", engine,
                                                                      index=False)
    out = load_responses(url)
    pd.testing.assert_series_equal(out["response"], typed["response"])
    assert out["answered_at"].tolist() == typed["answered_at"].tolist()
    q = load_responses(engine, query="SELECT * FROM responses WHERE participant = 'p2'")
    assert q["participant"].tolist() == ["p2"]
    with pytest.raises(ValueError, match="no table 'answers'"):
        load_responses(engine, table="answers")
    engine.dispose()


def test_analysis_never_imports_torch_or_pyrender():
    code = ("import sys, analysis, analysis.cli, analysis.report, analysis.power, analysis.plots;"
            "analysis.write_report;"
            "bad = [m for m in ('torch', 'pyrender', 'matplotlib.pyplot') if m in sys.modules];"
            "print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.requires_postgres
def test_load_postgres_typed_table():
    from conftest import require
    from pg_cluster import can_start, create_database, throwaway_cluster

    ok, why = can_start()
    require(ok, why)
    typed = validate_responses(_rows())
    with throwaway_cluster() as admin:
        url = create_database(admin, "analysis_load")
        engine = sa.create_engine(url)
        try:
            # real column types: BIGINT trial/plays, DOUBLE rt_ms, BOOLEAN, TIMESTAMPTZ
            typed[list(COLUMNS)].to_sql("responses", engine, index=False)
            out = load_responses(url)
        finally:
            engine.dispose()
    assert out["answered_at"].tolist() == typed["answered_at"].tolist()
    assert out["completed"].tolist() == typed["completed"].tolist()
    assert out["trial"].tolist() == [1, 1, 2, 1] and out["rt_ms"].isna().tolist()[3]
    assert out.loc[2, "experiment"] is None
