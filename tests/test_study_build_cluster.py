"""Stimulus builds on a Dask cluster (issue 38): a ``LocalCluster`` of 2 worker processes on
loopback builds a tiny study with a shared cache, and the package equals the local pool's (the
manifest's video hashes: libx264 here is deterministic); a worker killed with SIGKILL mid-build
loses nothing; a second build against the shared cache renders nothing, and one changed clip
renders only its videos; the dashboard link is printed; a scheduler that does not answer, or goes
away mid-build, is one line naming it (and the shared cache keeps every video received); workers
of another version are refused.

One module fixture makes the world, the local build, the cluster and the first cluster build;
sides are 64 px, clips 0.5 s, no anti-aliasing or shadow, so a video renders in about a second.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import socket
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import require
from study_build_support import require_default_models

from study.manifest.check import check_package
from study.manifest.reader import load_manifest
from study.stimuli.builder import build_study
from study.stimuli.cli import build_main

try:
    import distributed
except ImportError:  # the [cluster] extra; skipped, or failed under B2F_REQUIRE_ALL=1 (conftest.require)
    distributed = None

TOML = """
[study]
id = "cluster"
title = "Cluster"
[model]
checkpoint = "default"
converter = "default"
[clips]
paths = ["{w}/clip_00000.npy", "{w}/clip_00001.npy", "{w}/clip_00002.npy", "{w}/clip_00003.npy"]
main = 2
duration_s = 0.5
[style]
clip = "{style}/clip_00003.npy"
[[experiments]]
preset = "static"
[catch]
clips = 1
[presentation]
main_trials = 2
catch_trials = 1
[render]
width = 64
height = 64
inset_size = 24
inset_margin = 2
label_size = 12
antialias = "none"
contact_shadow = 0.0
"""


def _hashes(manifest) -> dict[str, str]:
    """Stimulus id -> video hash, the practice included."""
    out = {s.id: s.sha256 for s in manifest.stimuli}
    out["practice"] = manifest.practice.sha256
    return out


def _with_faces(built, name: str) -> Path:
    """A new package folder holding the local build's B2F faces (the renders are under test)."""
    shutil.copytree(built.tmp / "local" / "faces", built.tmp / name / "faces")
    return built.tmp / name


def _write_toml(path: Path, clips: Path, style: Path) -> Path:
    path.write_text(TOML.format(w=clips, style=style))
    return path


def _kill_a_busy_worker(client, videos: Path, timeout_s: float = 180) -> int:
    """SIGKILL the process of a worker that is rendering once the first video is in ``videos``;
    its pid."""
    deadline = time.monotonic() + timeout_s
    while not list(videos.glob("*.mp4")) and time.monotonic() < deadline:
        time.sleep(0.01)
    busy = [w for w, keys in client.processing().items() if keys]
    assert busy, "no worker was rendering when the first video arrived"
    pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
    os.kill(pid, signal.SIGKILL)
    return pid


class _Records(logging.Handler):
    """The messages logged while it is attached (the build runs in another thread)."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The local build, then the same study through ``b2f study build --scheduler --cache`` on a
    2-process ``LocalCluster``, one of whose workers is killed once the first video is in."""
    require(shutil.which("ffmpeg") is not None, "ffmpeg is not installed")
    require(distributed is not None, "the [cluster] extra (dask.distributed) is not installed")
    require_default_models()
    from b2f.synth.world import generate_world

    tmp = tmp_path_factory.mktemp("cluster")
    generate_world(tmp / "world", 4, seed=8, duration_s=1.5, progress=False)
    clips = tmp / "world" / "motion_data" / "smplx_322" / "synthetic"
    toml = _write_toml(tmp / "study.toml", clips, clips)
    local = build_study(toml, tmp / "local", workers=1, progress=False)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0", worker_dashboard_address=None)
    client = distributed.Client(cluster)
    pids_before = set(client.run(os.getpid).values())
    cache = (tmp / "shared-cache").as_uri()
    out = tmp / "on-cluster"
    shutil.copytree(tmp / "local" / "faces", out / "faces")  # the renders are under test, not B2F
    box: dict = {}
    logs, engine_log = _Records(), logging.getLogger("study.stimuli.dask_engine")
    level = engine_log.level
    engine_log.addHandler(logs)
    engine_log.setLevel(logging.INFO)
    thread = threading.Thread(target=lambda: box.update(result=build_study(
        toml, out, progress=False, scheduler=cluster.scheduler_address, cache=cache)))
    thread.start()
    killed = _kill_a_busy_worker(client, out / "videos")
    thread.join(timeout=300)
    engine_log.removeHandler(logs)
    engine_log.setLevel(level)
    assert not thread.is_alive() and "result" in box
    yield SimpleNamespace(tmp=tmp, clips=clips, toml=toml, local=local, cache=cache, client=client,
                          address=cluster.scheduler_address, out=out, result=box["result"], killed=killed,
                          pids_before=pids_before, logs=logs.messages, dashboard=client.dashboard_link,
                          cluster=cluster)
    client.close()
    cluster.close()


def test_cluster_build_equals_the_local_build(built):
    on_cluster = load_manifest(built.out)
    assert _hashes(on_cluster) == _hashes(built.local.manifest)  # libx264 here is deterministic
    assert check_package(built.out).ok


def _lp_threads() -> str | None:
    return os.environ.get("LP_NUM_THREADS")


def test_workers_rasterise_in_their_own_thread_when_they_fill_the_cpus(built):
    # 2 one-thread workers on this host: llvmpipe's own threads off where they fill the CPUs, as
    # in the local pool (the replaced worker too: the scheduler set it up with the same plugin)
    from render.stimulus import gl_threads_for

    inherited = _lp_threads()
    want = inherited if inherited is not None else gl_threads_for(2)
    got = built.client.run(_lp_threads)
    assert len(got) == 2 and set(got.values()) == {None if want is None else str(want)}


def test_a_killed_worker_loses_nothing(built):
    assert built.killed in built.pids_before
    built.client.wait_for_workers(2, timeout=60)  # the nanny started a new worker process
    assert built.killed not in set(built.client.run(os.getpid).values())
    manifest = load_manifest(built.out)
    files = sorted(p.stem for p in (built.out / "videos").glob("*.mp4"))
    assert files == sorted(set(_hashes(manifest).values()))  # none missing, none extra
    result = built.result  # every video received once: none came twice, none from a cache
    assert len(result.rendered_keys) == len(set(result.rendered_keys)) == result.rendered == built.local.rendered
    assert sorted(result.rendered_keys) == sorted(p.stem for p in (built.tmp / "shared-cache" / "videos").glob("*.json"))


def test_the_shared_cache_renders_only_what_changed(built, capsys):
    # another package folder (another machine): every video comes from the shared cache
    argv = [str(built.toml), "--out", str(_with_faces(built, "elsewhere")), "--scheduler", built.address,
            "--cache", built.cache, "--quiet"]
    assert build_main(argv) == 0
    assert f"rendered 0, up to date {built.local.rendered}," in capsys.readouterr().out
    again = load_manifest(built.tmp / "elsewhere")
    assert _hashes(again) == _hashes(built.local.manifest)
    assert check_package(built.tmp / "elsewhere").ok

    changed = next(s.clip for s in built.local.manifest.stimuli if s.kind == "main")
    edited = built.tmp / "edited"
    shutil.copytree(built.clips, edited)
    motion = np.load(edited / f"{changed}.npy")
    np.save(edited / f"{changed}.npy", motion * np.float32(1.02))  # the same clip, moved a little
    toml = _write_toml(built.tmp / "edited.toml", edited, built.clips)  # the style clip unchanged
    result = build_study(toml, _with_faces(built, "edited-pkg"), progress=False, scheduler=built.address,
                         cache=built.cache)
    ids = {(s.pair, s.method_side): s for s in built.local.manifest.stimuli}
    theirs = {s.sha256 for s in result.manifest.stimuli if s.clip == changed}
    assert theirs and result.rendered == len(theirs)
    for s in result.manifest.stimuli:
        old = ids[(s.pair, s.method_side)]
        assert (s.sha256 == old.sha256) == (s.clip != changed), s.pair
    # the practice plays a clip that is not a main one (clip_plan): not rendered again
    assert result.manifest.practice.sha256 == built.local.manifest.practice.sha256


def test_the_dashboard_link_is_printed(built):
    assert f"Dask dashboard: {built.dashboard}" in built.logs


def test_a_scheduler_that_does_not_answer_is_one_line(built, monkeypatch, capsys):
    from study.stimuli import dask_engine
    from toolkit.cli import main

    monkeypatch.setattr(dask_engine, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    rc = main(["study", "build", str(built.toml), "--out", str(_with_faces(built, "nowhere")),
               "--scheduler", address, "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("b2f study build: error: Dask scheduler " + address + ": cannot connect")


def test_workers_of_another_version_are_refused(built):
    from study.stimuli.dask_engine import check_versions, connect
    from study.stimuli.render_worker import WORKER_VERSION

    client = connect(built.address)  # the cluster's workers run this version
    client.close()
    versions = {"tcp://10.0.0.5:4000": WORKER_VERSION, "tcp://10.0.0.6:4000": "b2f-study 0.0.9 (build 1)"}
    with pytest.raises(ValueError, match=r"workers tcp://10\.0\.0\.6:4000 run b2f-study 0\.0\.9 \(build 1\), this client"):
        check_versions(built.address, versions)


def test_a_scheduler_gone_mid_build_is_one_error_and_the_cache_keeps_what_arrived(built, monkeypatch):
    """The module's last test: it closes the module's cluster once the first video is in."""
    from study.stimuli import dask_engine

    monkeypatch.setattr(dask_engine, "CONNECT_TIMEOUT_S", 1.0)  # how long the client tries to reconnect
    out, cache = _with_faces(built, "gone"), (built.tmp / "gone-cache").as_uri()

    def stop_the_scheduler() -> None:
        deadline = time.monotonic() + 180
        while not list((out / "videos").glob("*.mp4")) and time.monotonic() < deadline:
            time.sleep(0.01)
        built.cluster.close()  # workers, then the scheduler

    stopper = threading.Thread(target=stop_the_scheduler)
    stopper.start()
    with pytest.raises(ConnectionError, match=f"^Dask scheduler {built.address}: lost during the build") as err:
        build_study(built.toml, out, progress=False, scheduler=built.address, cache=cache)
    stopper.join()
    assert "\n" not in str(err.value)
    received = sorted(p.stem for p in (out / "videos").glob("*.mp4"))
    assert 0 < len(received) < built.local.rendered
    # what a rerun takes from the shared cache (test_the_shared_cache_renders_only_what_changed):
    # every video received, each with its record
    records = [json.loads(p.read_text()) for p in (built.tmp / "gone-cache" / "videos").glob("*.json")]
    assert sorted(r["sha256"] for r in records) == received
    assert sorted(p.stem for p in (built.tmp / "gone-cache" / "blobs").glob("*.mp4")) == received
