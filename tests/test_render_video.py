"""Frames -> MP4 through the real ffmpeg: codec, pixel format, frame count, faststart, atomicity."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import require

from render.config import RenderConfig
from render.video import VideoWriter, probe, write_png


def _frames(n: int, h: int = 48, w: int = 64) -> list[np.ndarray]:
    out = []
    for i in range(n):
        f = np.zeros((h, w, 3), dtype=np.uint8)
        f[..., 0] = 20 * i  # a frame-dependent level the decoder must reproduce
        f[..., 1] = 128
        out.append(f)
    return out


@pytest.mark.requires_ffmpeg
def test_mp4_is_h264_yuv420p_faststart(tmp_path, ffmpeg_exe):
    require(shutil.which("ffprobe") is not None, "no ffprobe binary")
    cfg = RenderConfig(ffmpeg=ffmpeg_exe)
    out = tmp_path / "clip.mp4"
    with VideoWriter(out, 64, 48, cfg) as w:
        for f in _frames(12):
            w.write(f)
    facts = probe(out)
    assert facts == {"codec": "h264", "pix_fmt": "yuv420p", "width": 64, "height": 48, "frames": 12,
                     "fps": 30.0, "faststart": True}  # fmt: skip
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]  # no temp file left

    import subprocess

    raw = subprocess.run([ffmpeg_exe, "-v", "error", "-i", str(out), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                         check=True, capture_output=True).stdout  # fmt: skip
    decoded = np.frombuffer(raw, np.uint8).reshape(-1, 48, 64, 3)
    assert len(decoded) == 12
    # yuv420p + crf 20 is lossy: levels within a few units
    for i, f in enumerate(decoded):
        assert abs(float(f[..., 0].mean()) - 20 * i) < 6
        assert abs(float(f[..., 1].mean()) - 128) < 6


def test_odd_size_and_bad_frames_are_refused(tmp_path, ffmpeg_exe):
    cfg = RenderConfig(ffmpeg=ffmpeg_exe)
    with pytest.raises(ValueError, match="even"):
        VideoWriter(tmp_path / "x.mp4", 63, 48, cfg)
    with pytest.raises(FileNotFoundError):
        VideoWriter(tmp_path / "missing" / "x.mp4", 64, 48, cfg)
    with pytest.raises(ValueError, match="uint8"):
        with VideoWriter(tmp_path / "x.mp4", 64, 48, cfg) as w:
            w.write(np.zeros((48, 64, 3), dtype=np.float32))
    assert list(tmp_path.iterdir()) == []  # a failed encode leaves nothing behind


def test_poster_png_round_trip(tmp_path):
    from PIL import Image

    img = _frames(3)[2]
    path = write_png(img, tmp_path / "poster.png")
    with Image.open(path) as im:
        assert np.array_equal(np.asarray(im), img)
