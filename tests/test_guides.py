"""The README's guides, run as written on tiny data.

Each guide's commands are read from the README's ``<!-- guide:NAME -->`` block, so the README and
this test cannot drift apart. Each command runs as a real ``b2f`` process in a temporary folder
that the test first fills with tiny inputs in the formats a user would have. Where a guide shows
full-scale settings (the published model size, 4 GPUs), the substitutions applied are listed
next to the test.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import requests
from conftest import REPO_ROOT, require

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

README = REPO_ROOT / "README.md"
BIN = Path(sys.executable).parent


def guide_commands(name: str) -> list[str]:
    """The command lines of the README block marked ``<!-- guide:name -->``."""
    text = README.read_text()
    m = re.search(rf"<!-- guide:{re.escape(name)} -->\s*```bash\n(.*?)```", text, re.S)
    assert m, f"README has no guide block {name!r}"
    return [line.strip() for line in m.group(1).splitlines() if line.strip() and not line.startswith("#")]


def run(cmd: str, cwd: Path, timeout: float = 600, substitutions: dict[str, str] | None = None) -> str:
    """Run one guide command (``b2f`` and ``torchrun`` from this environment)."""
    for old, new in (substitutions or {}).items():
        cmd = cmd.replace(old, new)
    argv = shlex.split(cmd)
    if argv[0] in {"b2f", "torchrun"}:
        argv[0] = str(BIN / argv[0])
    env = dict(os.environ, PYOPENGL_PLATFORM=os.environ.get("PYOPENGL_PLATFORM", "osmesa"))
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, f"{cmd!r} failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def clips_dir(tmp_path_factory) -> Path:
    """A few short Motion-X clips (the synthetic world writes the real Motion-X layout)."""
    from b2f.synth import generate_world

    root = tmp_path_factory.mktemp("motionx")
    generate_world(root, n_clips=8, seed=3, duration_s=7.0, progress=False)
    return root


def _small_study_toml(src: Path, clips: Path, style_clip: Path) -> str:
    """examples/study.toml edited as the guide says, plus small sizes so the test is quick."""
    text = src.read_text()
    cfg = tomllib.loads(text)
    assert "synthetic" in cfg["clips"] and "clip_id" in cfg["style"], "the guide's edit no longer applies"
    text = re.sub(r"^synthetic = .*$", f'directory = "{clips}"', text, flags=re.M)
    text = re.sub(r"^\[style\]\n(clip_id = .*\n)(frames = .*\n)?", f'[style]\nclip = "{style_clip}"\n', text, flags=re.M)
    # tiny: 2 main clips of 2 s, 1 catch clip, 128-px sides
    text = re.sub(r"^main = 8 .*$", "main = 2", text, flags=re.M)
    text = re.sub(r"^duration_s = 6.0 .*$", "duration_s = 2.0", text, flags=re.M)
    text = re.sub(r"^clips = 2 .*$", "clips = 1", text, flags=re.M)
    text = re.sub(r"^main_trials = 8$", "main_trials = 2", text, flags=re.M)
    text = re.sub(r"^catch_trials = 2$", "catch_trials = 1", text, flags=re.M)
    render = ("[render]\nwidth = 128\nheight = 128\ninset_size = 44\ninset_margin = 3\n"
              "inset_border = 1\nlabel_size = 12\ndivider = 2\n")
    text = re.sub(r"^\[render\]\n(?:[^\[].*\n?)*", render, text, flags=re.M)
    tomllib.loads(text)  # still valid
    return text


@pytest.fixture(scope="module")
def built_study(tmp_path_factory, clips_dir: Path) -> Path:
    """Guide 'generate stimuli for your own clips', run as written."""
    require(shutil.which("ffmpeg") is not None, "ffmpeg is needed to build a study")
    work = tmp_path_factory.mktemp("guide_stimuli")
    motion = clips_dir / "motion_data" / "smplx_322"
    shutil.copytree(motion, work / "my_clips")
    style = sorted((work / "my_clips").rglob("*.npy"))[-1]
    toml = _small_study_toml(REPO_ROOT / "examples" / "study.toml", work / "my_clips", style)
    (work / "my_study.toml").write_text(toml)
    for cmd in guide_commands("stimuli"):
        run(cmd, work)
    assert (work / "my_study" / "manifest.json").is_file()
    assert (work / "my_study" / "contact_sheet.png").is_file()
    return work


def test_guide_generate_stimuli(built_study: Path) -> None:
    import json

    manifest = json.loads((built_study / "my_study" / "manifest.json").read_text())
    assert {e["name"] for e in manifest["experiments"]} == {"static", "misaligned"}
    assert all((built_study / "my_study" / s["file"]).is_file() for s in manifest["stimuli"])


def test_guide_serve_and_analyze(built_study: Path) -> None:
    """Guides 'run a study' and 'analyze': init the DB, print the Prolific URL, serve, a
    participant answers through the server, export, analyze."""
    from study.simulate.http_participant import SimulatedParticipant
    from toolkit.demo import make_policy, stimulus_index

    work = built_study
    policy = make_policy("mild", stimulus_index(work / "my_study"))  # passes the catch trials
    init, prolific, serve = guide_commands("serve")
    run(init, work)
    out = run(prolific, work)
    assert "PROLIFIC_PID" in out
    port = _free_port()
    argv = shlex.split(serve.replace("--port 8000", f"--port {port}"))
    argv[0] = str(BIN / "b2f")
    server = subprocess.Popen(argv, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        _wait_for(f"http://127.0.0.1:{port}/", server)
        for i in range(2):
            p = SimulatedParticipant(f"http://127.0.0.1:{port}/?PROLIFIC_PID=guide{i}&STUDY_ID=s&SESSION_ID=x{i}",
                                     policy=policy, seed=i)
            assert p.run().completed
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=20)
        server.stdout.close()
    for cmd in guide_commands("analyze"):
        run(cmd, work)
    import pandas as pd

    responses = pd.read_csv(work / "responses.csv")
    assert responses["participant"].nunique() == 2
    assert (work / "analysis" / "report.html").is_file()
    assert (work / "analysis" / "preferences.csv").is_file()


def test_guide_official_weights(tmp_path: Path, reference_dir: Path, clips_dir: Path) -> None:
    """Guide 'use the authors' released weights'. Their B2F weights are not available; a state
    dict in their layout (the conformance file's perturbed network, saved the way their code
    saves one) stands in for ``model_ours.pth``; their real converter is ``model_arkit.pt``."""
    import torch

    ref = torch.load(reference_dir / "b2f_official_conformance.pt", weights_only=True)
    torch.save(ref["state_dict"], tmp_path / "model_ours.pth")
    shutil.copy(reference_dir / "flame_to_arkit_official.pt", tmp_path / "model_arkit.pt")
    clips = sorted((clips_dir / "motion_data" / "smplx_322").rglob("*.npy"))
    shutil.copy(clips[0], tmp_path / "clip.npy")
    shutil.copy(clips[1], tmp_path / "style_clip.npy")
    for cmd in guide_commands("official"):
        run(cmd, tmp_path)
    face = __import__("numpy").load(tmp_path / "face.npz")
    assert face["expression"].shape[1] == 50 and face["jaw"].shape[1] == 3
    import pandas as pd

    csv = next((tmp_path / "face_export").glob("*.csv"))
    assert len(pd.read_csv(csv)) == face["expression"].shape[0]


def test_guide_mocap(tmp_path: Path, clips_dir: Path, monkeypatch) -> None:
    """Guide 'bring your own mocap': a CMU-style BVH from the tests' generator (120 fps, cm,
    A-pose) stands in for ``take_01.bvh``; ``b2f render`` gets ``--size 64 --max-frames 12``."""
    require(shutil.which("ffmpeg") is not None, "ffmpeg is needed to render")
    from b2f.mocap.synthetic_bvh import make_bvh

    monkeypatch.setenv("B2F_CACHE_DIR", str(tmp_path / "cache"))  # the commands' import cache
    (tmp_path / "take_01.bvh").write_text(make_bvh("cmu", rest="apose", fps=120.0, seconds=1.0).text)
    shutil.copy(sorted((clips_dir / "motion_data" / "smplx_322").rglob("*.npy"))[0], tmp_path / "style_clip.npy")
    subs = {"--out pair.mp4": "--out pair.mp4 --size 64 --max-frames 12"}
    for cmd in guide_commands("mocap"):
        run(cmd, tmp_path, substitutions=subs)
    import numpy as np

    assert np.load(tmp_path / "take_01.npy").shape == (31, 322)
    with np.load(tmp_path / "face.npz") as z:
        assert z["expression"].shape == (31, 50)
    assert (tmp_path / "pair.mp4").stat().st_size > 0
    assert len(list((tmp_path / "cache" / "imports").glob("*.npy"))) == 1  # imported once, then cached


def test_guide_train(tmp_path: Path, clips_dir: Path) -> None:
    """Guide 'train on Motion-X', with ``--preset tiny --steps 2 --batch-size 2`` for ``--preset paper --epochs
    300`` and 2 CPU processes (gloo) for 4 GPUs."""
    shutil.copytree(clips_dir / "motion_data", tmp_path / "motionx" / "motion_data")
    shutil.copytree(clips_dir / "motion_data", tmp_path / "motionx_test" / "motion_data")
    subs = {"--preset paper --epochs 300": "--preset tiny --steps 2 --batch-size 2", "--nproc_per_node 4": "--nproc_per_node 2"}
    for cmd in guide_commands("train"):
        run(cmd, tmp_path, substitutions=subs)
    assert (tmp_path / "runs" / "b2f" / "final.pt").is_file()
    assert (tmp_path / "runs" / "b2f_ddp" / "final.pt").is_file()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for(url: str, proc: subprocess.Popen, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"server exited: {proc.stdout.read().decode()[-2000:]}"
        try:
            requests.get(url, timeout=1)
            return
        except requests.ConnectionError:
            time.sleep(0.3)
    raise AssertionError(f"{url} did not answer within {timeout} s")
