"""Reading back stimulus videos: probe (ffprobe) and decode (ffmpeg) through plain subprocesses.

Used by the package check, the instructed-catch burn-in and the tests. ``subprocess.run`` closes
every pipe it opens (imageio-ffmpeg's frame generator leaves its pipes to the garbage collector).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import imageio_ffmpeg
import numpy as np


def find_exe(name: str) -> str:
    exe = shutil.which(name)
    if exe is None and name == "ffmpeg":
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    if exe is None:
        raise FileNotFoundError(f"{name}: not found on PATH")
    return exe


@dataclass
class VideoProbe:
    """What the decoder says about a video."""

    frames: int
    width: int
    height: int
    fps: float
    codec: str | None = None
    pix_fmt: str | None = None
    faststart: bool | None = None


def _faststart(path: Path) -> bool:
    """Whether the ``moov`` atom comes before ``mdat`` (the video can start before it is loaded)."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    moov, mdat = head.find(b"moov"), head.find(b"mdat")
    return moov != -1 and (mdat == -1 or moov < mdat)


def _faststart(path: Path) -> bool:
    """Whether the ``moov`` atom comes before ``mdat`` (the video can start before it is loaded)."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    moov, mdat = head.find(b"moov"), head.find(b"mdat")
    return moov != -1 and (mdat == -1 or moov < mdat)


def probe_video(path: str | Path) -> VideoProbe:
    """Decode ``path`` fully with ffprobe and count its frames.

    Raises ``ValueError`` if ffprobe cannot read it.
    """
    path = Path(path)
    out = subprocess.run(
        [find_exe("ffprobe"), "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
         "stream=nb_read_frames,width,height,r_frame_rate,codec_name,pix_fmt", "-of", "json", str(path)],
        capture_output=True, text=True, timeout=300,
    )
    if out.returncode != 0:
        raise ValueError(f"{path}: ffprobe cannot read it ({out.stderr.strip()[:200]})")
    streams = json.loads(out.stdout).get("streams") or []
    if not streams:
        raise ValueError(f"{path}: no video stream")
    s = streams[0]
    num, _, den = str(s.get("r_frame_rate", "0/1")).partition("/")
    return VideoProbe(frames=int(s.get("nb_read_frames", 0)), width=int(s["width"]),
                      height=int(s["height"]), fps=float(num) / float(den or 1),
                      codec=s.get("codec_name"), pix_fmt=s.get("pix_fmt"), faststart=_faststart(path))


def decode_video(path: str | Path) -> np.ndarray:
    """All frames of a video as ``(T, H, W, 3)`` uint8 RGB."""
    path = Path(path)
    p = probe_video(path)
    out = subprocess.run(
        [find_exe("ffmpeg"), "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True, timeout=600,
    )
    if out.returncode != 0:
        raise ValueError(f"{path}: ffmpeg cannot decode it ({out.stderr.decode(errors='replace')[:200]})")
    frame = p.width * p.height * 3
    n = len(out.stdout) // frame
    return np.frombuffer(out.stdout, np.uint8)[: n * frame].reshape(n, p.height, p.width, 3)
