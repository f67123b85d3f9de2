"""``b2f study export`` writes exactly the columns ``analysis`` validates (``contracts.responses``)."""

from __future__ import annotations

import csv

from server_support import Walker

import analysis.schema
from analysis.load import load_responses
from contracts.responses import COLUMNS
from toolkit.cli import main as b2f_main

pytest_plugins = ("server_fixtures",)  # fixtures: package_dir, db_url, app, client


def test_export_writes_exactly_the_columns_analysis_validates(app, client, db_url, tmp_path):
    w = Walker(client)
    w.enter()
    w.to_trials()
    w.answer_all()
    assert w.post("complete").status_code == 200
    out = tmp_path / "responses.csv"
    assert b2f_main(["study", "export", "--db", db_url, "--out", str(out)]) == 0
    with open(out, newline="", encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == COLUMNS == analysis.schema.COLUMNS  # one owner, same order
    table = load_responses(out)  # the analysis' own validation accepts the file as it is
    assert list(table.columns[: len(COLUMNS)]) == list(COLUMNS) and len(table) == 30
