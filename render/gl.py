"""Choose the headless OpenGL platform: EGL when a GPU is present, else OSMesa.

Call :func:`configure` in an entry point (``render.cli``, a worker process's initializer, a test
session) **before** anything imports pyrender or PyOpenGL; library modules never do.
"""

from __future__ import annotations

import ctypes.util
import logging
import os
import sys
from collections.abc import MutableMapping
from pathlib import Path

logger = logging.getLogger(__name__)

PLATFORMS = ("osmesa", "egl")


def gpu_present() -> bool:
    """True when an NVIDIA or DRM render device and an EGL library are visible."""
    devices = Path("/dev/nvidia0").exists() or any(Path("/dev/dri").glob("renderD*"))
    return devices and ctypes.util.find_library("EGL") is not None


def choose_platform(environ: MutableMapping[str, str] | None = None) -> str:
    """The platform to use: ``$PYOPENGL_PLATFORM`` if set, else ``egl`` with a GPU, else
    ``osmesa``."""
    env = os.environ if environ is None else environ
    chosen = env.get("PYOPENGL_PLATFORM")
    if chosen:
        if chosen not in PLATFORMS:
            raise ValueError(f"PYOPENGL_PLATFORM={chosen!r}: headless rendering needs one of {', '.join(PLATFORMS)}")
        return chosen
    return "egl" if gpu_present() else "osmesa"


def configure(environ: MutableMapping[str, str] | None = None) -> str:
    """Set ``PYOPENGL_PLATFORM`` (if unset) for this process and return it.

    Raises ``RuntimeError`` when PyOpenGL was already imported under another platform.
    """
    env = os.environ if environ is None else environ
    if not env.get("PYOPENGL_PLATFORM") and env is os.environ and "OpenGL.platform" in sys.modules:
        raise RuntimeError("PyOpenGL was imported before render.gl.configure(); call it first in the entry point")
    platform = choose_platform(env)
    env["PYOPENGL_PLATFORM"] = platform
    logger.debug("OpenGL platform: %s", platform)
    return platform


def require_configured() -> None:
    """Raise ``RuntimeError`` unless an entry point chose a headless platform."""
    if os.environ.get("PYOPENGL_PLATFORM") not in PLATFORMS:
        raise RuntimeError(
            "PYOPENGL_PLATFORM is not set to osmesa or egl: call render.gl.configure() in your entry "
            "point before rendering (and before importing pyrender)"
        )


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask: ``taskset``, a container's cpuset), else
    the machine's count."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)
