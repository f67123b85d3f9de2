"""A build killed mid-render (SIGKILL of the whole process group) leaves no half-written video and
no manifest; the next build renders only what is missing and the package checks clean."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

from conftest import REPO_ROOT, require
from study_build_support import require_default_models

from contracts.files import sha256_file
from study.manifest.check import check_package
from study.stimuli.builder import build_study

TOML = """
[study]
id = "resume"
title = "Resume"
[model]
checkpoint = "default"
converter = "default"
[clips]
paths = ["{w}/clip_00000.npy", "{w}/clip_00001.npy", "{w}/clip_00002.npy", "{w}/clip_00003.npy"]
main = 2
duration_s = 1.0
[style]
clip = "{w}/clip_00003.npy"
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
"""


def test_killed_build_leaves_only_whole_files_and_resumes(tmp_path):
    require(shutil.which("ffmpeg") is not None, "ffmpeg is not installed")
    from b2f.synth.world import generate_world

    world = tmp_path / "world"
    generate_world(world, 4, seed=8, duration_s=1.5, progress=False)
    require_default_models()
    toml = tmp_path / "study.toml"
    toml.write_text(TOML.format(w=world / "motion_data" / "smplx_322" / "synthetic"))
    pkg = tmp_path / "pkg"

    # a real `b2f study build` in its own process group, killed once the first video is in place
    proc = subprocess.Popen([sys.executable, "-m", "toolkit.cli", "study", "build", str(toml), "--out", str(pkg),
                             "--workers", "1", "--quiet"], cwd=REPO_ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while not list((pkg / "videos").glob("*.mp4")) and time.monotonic() < deadline:
            assert proc.poll() is None, "the build ended before it could be interrupted"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    videos = list((pkg / "videos").glob("*.mp4"))
    assert videos, "no video was rendered before the deadline"
    assert not (pkg / "manifest.json").exists()
    for v in videos:  # every file in videos/ is complete: its name is its content hash
        assert sha256_file(v) == v.stem
    done_before = len(videos)

    result = build_study(toml, pkg, workers=1, progress=False)
    total = len(result.manifest.stimuli) + 1  # + practice
    assert result.reused >= done_before and result.rendered == total - result.reused
    assert check_package(pkg).ok
    assert not (pkg / ".cache" / "tmp").exists()
