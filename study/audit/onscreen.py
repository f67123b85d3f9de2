"""On screen: the face inset's pixel motion energy, decoded from the MP4 itself (``docs/audit.md``).

The inset of each side sits where ``render.config.RenderConfig.inset_box`` puts it (inside its
light border). Its motion energy is the mean absolute frame-to-frame change of the grey level
(0..255) over the inset's pixels and frames. A face that moves in the data but not on screen (a
rendering or conversion that mutes it) shows up as a side with energy near 0.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from render.config import RenderConfig
from study.manifest.media import find_exe, probe_video


def inset_regions(render_config: RenderConfig) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
    """``(rows, cols)`` of the left and the right inset's interior in the composed frame."""
    x0, y0, x1, y1 = render_config.inset_box()
    b = render_config.inset_border
    rows = slice(y0 + b, y1 - b)
    w = render_config.width
    return (rows, slice(x0 + b, x1 - b)), (rows, slice(w + x0 + b, w + x1 - b))


def decode_grey(video: str | Path) -> np.ndarray:
    """Every frame of ``video`` as ``(T, H, W)`` uint8 grey levels, decoded by the ffmpeg that
    imageio-ffmpeg ships (or the system's): a plain subprocess whose pipes are closed, which
    imageio's frame generator does not guarantee."""
    video = Path(video)
    probe = probe_video(video)
    out = subprocess.run([find_exe("ffmpeg"), "-v", "error", "-i", str(video), "-f", "rawvideo",
                          "-pix_fmt", "gray", "-"], capture_output=True, timeout=600)
    if out.returncode != 0:
        raise ValueError(f"{video}: ffmpeg cannot decode it ({out.stderr.decode(errors='replace')[:200]})")
    size = probe.width * probe.height
    n = len(out.stdout) // size
    return np.frombuffer(out.stdout, np.uint8)[: n * size].reshape(n, probe.height, probe.width)


def inset_motion_energy(video: str | Path, render_config: RenderConfig) -> tuple[float, float]:
    """``(left, right)`` inset motion energy of a side-by-side stimulus: grey levels per pixel per
    frame (mean |frame-to-frame change| of the inset interior)."""
    frames = decode_grey(video)
    if frames.shape[0] < 2:
        raise ValueError(f"{video}: fewer than two frames decoded")
    out = []
    for rows, cols in inset_regions(render_config):
        patch = frames[:, rows, cols].astype(np.int16)  # (T, h, w)
        out.append(float(np.abs(np.diff(patch, axis=0)).mean()))
    return out[0], out[1]
