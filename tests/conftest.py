"""Shared test fixtures.

``B2F_REQUIRE_ALL=1`` (set by ``.ci/run``) turns every "system part missing" skip into a failure,
so CI can never pass by skipping OSMesa, ffmpeg, PostgreSQL, Chromium or the reference data.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

# The test session is an entry point: choose the headless GL platform before pyrender loads.
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

REPO_ROOT = Path(__file__).resolve().parents[1]
REFERENCE_DIR = REPO_ROOT.parent / "shared" / "reference"


def require(condition: bool, reason: str) -> None:
    """Skip the calling test with ``reason`` unless ``condition``; fail instead under CI's
    ``B2F_REQUIRE_ALL=1``."""
    if condition:
        return
    if os.environ.get("B2F_REQUIRE_ALL") == "1":
        pytest.fail(f"required part missing (B2F_REQUIRE_ALL=1): {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """``../shared/reference`` beside the checkout (conformance data from the authors' code)."""
    require(REFERENCE_DIR.is_dir(), f"reference data folder {REFERENCE_DIR} is absent")
    return REFERENCE_DIR


def _gl_context_works() -> bool:
    try:
        from render.scene import OffscreenContext

        with OffscreenContext(8, 8):
            return True
    except Exception:  # noqa: BLE001 - any failure means "no GL"
        return False


@pytest.fixture(scope="session")
def gl_ok() -> None:
    """A headless OpenGL context (OSMesa, or EGL on a GPU machine) can be made."""
    require(_gl_context_works(), "no headless OpenGL context (OSMesa/EGL)")


@pytest.fixture(scope="session")
def ffmpeg_exe() -> str:
    """Path of an ffmpeg binary (system or imageio-ffmpeg's)."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        try:
            import imageio_ffmpeg

            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except Exception:  # noqa: BLE001 - any failure means "no ffmpeg"
            exe = None
    require(exe is not None, "no ffmpeg binary found")
    return exe
