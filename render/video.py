"""Frames -> MP4 through a real ffmpeg subprocess (raw RGB on a pipe), and poster PNGs.

Output plays in every browser: H.264 (libx264), yuv420p, even sizes, constant frame rate,
``-movflags +faststart``. The file is written to a temporary name beside the target and moved
into place with ``os.replace`` only after ffmpeg succeeded. Frames are handed to a writer thread
so rendering and encoding overlap.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import shutil
import subprocess
import threading
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from PIL import Image

from render.config import RenderConfig

logger = logging.getLogger(__name__)


def ffmpeg_executable(config: RenderConfig | None = None) -> str:
    """The ffmpeg binary: ``config.ffmpeg``, else the system one, else imageio-ffmpeg's."""
    if config is not None and config.ffmpeg:
        return config.ffmpeg
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    return imageio_ffmpeg.get_ffmpeg_exe()


def _tmp_beside(path: Path, suffix: str) -> Path:
    return path.with_name(f".{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp{suffix}")


class VideoWriter:
    """``with VideoWriter(path, width, height, config) as w: w.write(frame)``.

    Parameters
    ----------
    path : target ``.mp4``.
    width, height : frame size in pixels (both even).
    config : fps, crf, preset, encoder threads, ffmpeg binary.
    """

    def __init__(self, path: str | Path, width: int, height: int, config: RenderConfig) -> None:
        if width % 2 or height % 2:
            raise ValueError(f"{path}: video size {width}x{height} must be even for yuv420p")
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise FileNotFoundError(f"{self.path.parent}: output folder does not exist")
        self.width, self.height, self.config = width, height, config
        self.frames = 0
        self.encode_s = 0.0  # time the writer thread spent waiting on ffmpeg
        self._tmp = _tmp_beside(self.path, ".mp4")
        self._proc: subprocess.Popen | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=8)
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    def command(self) -> list[str]:
        c = self.config
        return [
            ffmpeg_executable(c), "-hide_banner", "-loglevel", "error", "-y",
            "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{self.width}x{self.height}",
            "-r", str(c.fps), "-i", "pipe:0", "-an",
            "-c:v", "libx264", "-preset", c.preset, "-crf", str(c.crf),
            "-pix_fmt", "yuv420p", "-r", str(c.fps), "-threads", str(c.encode_threads),
            "-movflags", "+faststart", "-f", "mp4", str(self._tmp),
        ]  # fmt: skip

    def __enter__(self) -> VideoWriter:
        self._proc = subprocess.Popen(self.command(), stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        self._thread = threading.Thread(target=self._pump, name="ffmpeg-writer", daemon=True)
        self._thread.start()
        return self

    def _pump(self) -> None:
        assert self._proc is not None and self._proc.stdin is not None
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is not None:
                continue  # drain
            t0 = time.perf_counter()
            try:
                self._proc.stdin.write(item)
            except (BrokenPipeError, OSError) as exc:
                self._error = exc
            self.encode_s += time.perf_counter() - t0

    def write(self, frame: np.ndarray) -> None:
        """Queue one ``(height, width, 3)`` uint8 RGB frame."""
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame must be ({self.height}, {self.width}, 3) uint8, got {frame.shape} {frame.dtype}")
        if self._error is not None:
            raise RuntimeError(f"ffmpeg stopped accepting frames: {self._stderr()}")
        self._queue.put(np.ascontiguousarray(frame).tobytes())
        self.frames += 1

    def _stderr(self) -> str:
        if self._proc is None or self._proc.stderr is None:
            return ""
        try:
            return self._proc.stderr.read().decode(errors="replace").strip()[-2000:]
        except (OSError, ValueError):
            return ""

    def _close_stderr(self) -> None:
        if self._proc is not None and self._proc.stderr is not None:
            self._proc.stderr.close()

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self._proc is not None and self._thread is not None
        self._queue.put(None)
        self._thread.join()
        t0 = time.perf_counter()
        try:
            if self._proc.stdin is not None:
                self._proc.stdin.close()
        except (BrokenPipeError, OSError):
            pass
        if exc_type is not None:
            self._proc.kill()
            self._proc.wait()
            self._close_stderr()
            self._tmp.unlink(missing_ok=True)
            return
        rc = self._proc.wait()
        self.encode_s += time.perf_counter() - t0
        err = self._stderr()
        self._close_stderr()
        if rc != 0 or self._error is not None or self.frames == 0:
            self._tmp.unlink(missing_ok=True)
            raise RuntimeError(f"ffmpeg failed for {self.path} (exit {rc}, {self.frames} frames): {err}")
        os.replace(self._tmp, self.path)
        logger.info("wrote %s (%d frames)", self.path, self.frames)


def write_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an RGB ``(H, W, 3)`` uint8 image as PNG atomically."""
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path.parent}: output folder does not exist")
    tmp = _tmp_beside(path, ".png")
    try:
        Image.fromarray(image).save(tmp, format="PNG", optimize=True)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def probe(path: str | Path, ffprobe: str | None = None) -> dict:
    """Stream facts of a video via ffprobe: codec, pix_fmt, width, height, frames, fps, and
    whether the ``moov`` atom precedes ``mdat`` (faststart)."""
    path = Path(path)
    exe = ffprobe or shutil.which("ffprobe")
    if exe is None:
        raise FileNotFoundError("ffprobe: not found on PATH")
    out = subprocess.run(
        [exe, "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
         "stream=codec_name,pix_fmt,width,height,nb_read_frames,r_frame_rate", "-of", "json", str(path)],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    s = json.loads(out)["streams"][0]
    num, den = (int(x) for x in s["r_frame_rate"].split("/"))
    head = path.read_bytes()[: 1 << 16]
    moov, mdat = head.find(b"moov"), head.find(b"mdat")
    return {
        "codec": s["codec_name"], "pix_fmt": s["pix_fmt"], "width": int(s["width"]),
        "height": int(s["height"]), "frames": int(s["nb_read_frames"]), "fps": num / den,
        "faststart": moov != -1 and (mdat == -1 or moov < mdat),
    }  # fmt: skip
