"""Entries that do not queue and scale-out (``bench/bench_scaleout.py`` in a short form): a burst of
entries on SQLite and on three instances behind nginx on PostgreSQL stays balanced, and with one of
the three instances SIGKILLed mid-run every participant completes, nothing is lost or duplicated and
no worker takes part twice. (The latency targets are the benchmark's, not this test's.)"""

from __future__ import annotations

import json
import subprocess
import sys

import pg_cluster
import pytest
from conftest import REPO_ROOT, require
from nginx_support import can_start


@pytest.mark.slow
def test_burst_and_three_instances_with_one_killed(tmp_path, ffmpeg_exe):
    require(*pg_cluster.can_start())
    require(*can_start())
    out = tmp_path / "scale.json"
    proc = subprocess.run([sys.executable, str(REPO_ROOT / "bench" / "bench_scaleout.py"), "--burst", "60",
                           "--burst-s", "6", "--participants", "24", "--pace", "20", "--arrival-s", "10",
                           "--duration-s", "1", "--ffmpeg", ffmpeg_exe, "--json", str(out)],
                          capture_output=True, text=True, timeout=600, cwd=REPO_ROOT)
    summary = json.loads(out.read_text()) if out.is_file() else {}
    assert summary, proc.stdout[-2000:] + proc.stderr[-2000:]
    for b in summary["bursts"]:
        assert b["codes"] == {"302": 60} and b["participants"] == 60, b
        assert b["fill_spread"] <= 1 and b["without_slot"] == 0, b
    s = summary["scaleout"]
    assert s["killed_at_s"] is not None  # the instance was really killed mid-run
    assert s["completed"] == s["participants"] == 24
    assert s["lost"] == 0 and s["duplicated"] == 0 and s["workers_twice"] == 0
    assert s["acked"] == s["new_rows"] == 24 * 30
    assert s["fill_spread"] <= 1 and s["without_slot"] == 0
