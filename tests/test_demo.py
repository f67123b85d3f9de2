"""``b2f demo`` end to end on very small sizes: every step runs for real (synthetic world,
training, evaluation, study build with OSMesa + ffmpeg, the real HIT server over HTTP, export,
analysis), the planted participants are found, and a rerun reuses what is up to date."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from conftest import require

SMALL = ["--train-clips", "12", "--clip-seconds", "7", "--train-steps", "6", "--train-batch", "4",
         "--arkit-steps", "20", "--study-clips", "2", "--stimulus-seconds", "1.5", "--render-size", "128",
         "--participants-per-experiment", "3", "--catch-failers-per-experiment", "1"]


def test_demo_end_to_end_and_rerun(tmp_path: Path, capsys, caplog) -> None:
    import logging

    caplog.set_level(logging.INFO, logger="toolkit.demo")
    require(shutil.which("ffmpeg") is not None, "ffmpeg is needed to render the study")
    from toolkit import demo

    out = tmp_path / "demo"
    assert demo.main(["--out", str(out), *SMALL]) == 0
    text = capsys.readouterr().out
    assert "Planted vs found" in text and "NO " not in text
    report = (out / "demo_report.md").read_text()
    assert "refused by the server" in report and "**NO**" not in report
    for path in ("analysis/report.html", "analysis/preferences.csv", "study/manifest.json",
                 "study/contact_sheet.png", "responses.csv", "evaluation.csv"):
        assert (out / path).is_file(), path
    state = json.loads((out / "demo_state.json").read_text())
    ckpt_mtime = (out / "runs" / "b2f_tiny" / "final.pt").stat().st_mtime_ns

    caplog.clear()
    assert demo.main(["--out", str(out), *SMALL]) == 0  # rerun: nothing retrained or re-rendered
    assert json.loads((out / "demo_state.json").read_text()) == state
    assert (out / "runs" / "b2f_tiny" / "final.pt").stat().st_mtime_ns == ckpt_mtime
    assert "study package: 0 videos rendered" in caplog.text
    manifest = json.loads((out / "study" / "manifest.json").read_text())
    assert all((out / "study" / s["file"]).is_file() for s in manifest["stimuli"])
