"""The paced load benchmark stays runnable: a few locust participants (its own process) against
real gunicorn behind a real nginx on SQLite, every acknowledged answer stored once, the per-endpoint
figures read, the old path's anchor and the framework's floor measured beside them."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO_ROOT


@pytest.mark.slow
def test_bench_load_runs_a_small_paced_study(tmp_path, ffmpeg_exe):
    out = tmp_path / "load.json"
    proc = subprocess.run([sys.executable, str(REPO_ROOT / "bench" / "bench_load.py"), "--db", "sqlite",
                           "--participants", "4", "--paces", "40", "--saturation", "--warmup", "0",
                           "--duration-s", "1", "--ffmpeg", ffmpeg_exe, "--workers", "2", "--threads", "2", "--run-time-s", "60",
                           "--floor-requests", "400", "--floor-at-rate-s", "4",
                           "--json", str(out)], capture_output=True, text=True, timeout=300, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads(out.read_text())
    old, run = summary["results"]
    assert old["anchor"] == "old path" and old["media"] == "flask" and old["flow"] == "old"
    assert run["media"] == "nginx" and run["flow"] == "page" and run["nginx_cpu_ms_per_answer"] is not None
    assert old["lost"] == old["duplicated"] == 0 and old["acked"] == old["answers"] == 4 * 10 * 3
    assert old["stats"]["POST answers"]["n"] == 4 * 10 * 3 + 4 * 6  # one request per answer, every 5th resent
    assert "GET media (range)" in old["server_stats"] and "GET media (range)" not in run["server_stats"]
    (floor,) = summary["floor"]
    assert floor["requests"] >= 400 and floor["cpu_ms_per_request"] > 0 and run["floor_ratio"] > 0
    for r in (old, run):  # the floor also at each run's own request rate
        assert r["floor_at_rate"]["rate"] == pytest.approx(r["app_requests_per_s"]) and r["floor_ratio_at_rate"] > 0
    assert [q["pace"] for q in summary["projection"]] == [1, 10, 100]
    assert run["lost"] == 0 and run["duplicated"] == 0 and run["failures"] == 0
    assert run["acked"] == run["answers"] == 4 * 10 * 3  # 10 trials x 3 questions each
    answers = run["stats"]["POST answers"]
    assert answers["n"] == 4 * 10 + 4 * 2  # one request per trial, every 5th resent once
    # the page's flow: the trials' events ride on the answers, the state on the pages
    assert "POST events" not in run["stats"] and "GET state" not in run["stats"] and run["stats"]["POST start"]["n"] == 4
    assert old["stats"]["POST events"]["n"] == 4 * (2 * 11 + 1) and old["stats"]["GET state"]["n"] == 4 * 3
    assert 0 < answers["p50_ms"] <= answers["p99_ms"] and run["server_cpu_ms_per_answer"] > 0
    # the server's own times from gunicorn's access log: every answer request, no slower than
    # the client saw it (client time = server time + the network and the load generator)
    server = run["server_stats"]["POST answers"]
    assert server["n"] == answers["n"]
    assert 0 < server["p50_ms"] <= server["p99_ms"] and server["p50_ms"] <= answers["p50_ms"] + 1
