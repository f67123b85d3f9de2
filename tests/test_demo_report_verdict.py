"""The demo report's sentence comparing the model with the ridge anchor (toolkit.demo.report)."""

from __future__ import annotations

import pandas as pd

from b2f.evaluation.evaluate import EvalRow, write_csv
from toolkit.demo.report import anchor_verdict


def _rows() -> list[EvalRow]:
    model = EvalRow("default", "fixed", 8, 0.05, 0.15, 0.2, 0, 0, 0, amplitude=0.8, l2_offset=0.03,
                    l2_motion=0.04, l2_motion_still=0.09)
    ridge = EvalRow("ridge", "ridge", 8, 0.06, 0.12, 0.2, 0, 0, 0, amplitude=0.7, l2_offset=0.02,
                    l2_motion=0.05, l2_motion_still=0.09)
    return [model, ridge]


def test_verdict_names_the_offset_and_motion_split(tmp_path):
    ev = pd.read_csv(write_csv(_rows(), tmp_path / "e.csv"))
    text = anchor_verdict(ev)[0]
    assert text.startswith("B2F beats the ridge anchor: ℓ2 aligned 0.0500 vs 0.0600 (0.83 ×)")
    assert "resting-face error 0.0300 (ridge 0.0200)" in text
    assert "motion error 0.0400 (ridge 0.0500; a face that does not move 0.0900)" in text


def test_verdict_of_a_table_written_before_the_split(tmp_path):
    ev = pd.read_csv(write_csv(_rows(), tmp_path / "e.csv")).drop(columns=["l2_offset", "l2_motion", "l2_motion_still"])
    text = anchor_verdict(ev)[0]
    assert "beats the ridge anchor" in text and "motion error" not in text
