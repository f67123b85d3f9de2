"""The renderer's public API: platform choice, import boundaries, the process pool."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from render.gl import choose_platform, configure, gpu_present, require_configured


def test_platform_choice():
    assert choose_platform({"PYOPENGL_PLATFORM": "egl"}) == "egl"
    assert choose_platform({}) == ("egl" if gpu_present() else "osmesa")
    with pytest.raises(ValueError, match="glx"):
        choose_platform({"PYOPENGL_PLATFORM": "glx"})
    env: dict[str, str] = {}
    assert configure(env) == env["PYOPENGL_PLATFORM"]


def test_llvmpipe_threads_follow_the_cpus_this_process_may_use():
    # a process pinned to one core (taskset, a container's cpuset) counts one CPU, so a single
    # render worker there rasterises in its own thread instead of spawning threads per core
    code = ("import os; from render.gl import usable_cpus; from render.stimulus import gl_threads_for; "
            "os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}); "
            "print(usable_cpus(), gl_threads_for(1))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["1", "0"]


def test_rendering_refuses_an_unconfigured_process(monkeypatch):
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    with pytest.raises(RuntimeError, match="configure"):
        require_configured()


def test_imports_do_not_load_gl_or_flask():
    # STYLE.md: render/ never imports Flask; nothing happens at import time (pyrender is imported
    # only when rendering starts, after the entry point chose the platform)
    code = (
        "import sys, render.stimulus, render.conditions, render.config, render.cli, render.gl, "
        "render.motion, render.video\n"
        "bad = [m for m in ('pyrender', 'OpenGL', 'flask') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_render_many_in_a_process_pool(tmp_path, ffmpeg_exe, gl_ok):
    from render.conditions import condition_side
    from render.config import RenderConfig
    from render.motion import demo_body
    from render.stimulus import PairJob, render_many

    cfg = RenderConfig(width=96, height=96, inset_size=32, inset_margin=4, label_size=12, ffmpeg=ffmpeg_exe)
    body = demo_body(4)
    face = np.full((4, 51), 0.5, np.float32)
    jobs = [PairJob(condition_side("aligned", body, face), condition_side(c, body), tmp_path / f"{c}.mp4", cfg)
            for c in ("static", "step")]  # fmt: skip
    infos = render_many(jobs, workers=2)
    assert [i.path.name for i in infos] == ["static.mp4", "step.mp4"]
    assert all(i.frames == 4 and i.width == 192 and i.path.stat().st_size == i.bytes for i in infos)
    assert infos[0].sha256 != infos[1].sha256
    with pytest.raises(ValueError, match="workers"):
        render_many(jobs, workers=0)
