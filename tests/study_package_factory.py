"""Write a small but valid study package (manifest format 1, docs/architecture.md) for the server
tests: real H.264 MP4s made by ffmpeg, both side orders of every pair, two experiments (static,
misaligned), catch pairs (step-motion and instructed) and a practice video.

The stimulus builder (issue 7) makes real packages; this factory only stands in for it in tests.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

QUESTIONS = [
    {"id": "naturalness", "text": "Which character's animation looks more natural & realistic?"},
    {"id": "engagement", "text": "Which character's animation is more engaging & immersive?"},
    {"id": "expressiveness", "text": "Which character's emotions & intentions are expressed more clearly?"},
]
SCALE = [
    {"value": "strongly_a", "label": "Strongly A"},
    {"value": "slightly_a", "label": "Slightly A"},
    {"value": "no_difference", "label": "No difference"},
    {"value": "slightly_b", "label": "Slightly B"},
    {"value": "strongly_b", "label": "Strongly B"},
]


def _encode(ffmpeg: str, out_dir: Path, count: int, duration_s: float, size: str) -> list[tuple[str, int]]:
    """Encode ``count`` test-pattern videos in one ffmpeg run (each output carries its own title
    metadata, so every file has its own content hash); returns ``[(sha256, bytes)]``, files named
    ``<sha>.mp4``."""
    cmd = [ffmpeg, "-loglevel", "error", "-y", "-f", "lavfi", "-i",
           f"testsrc=size={size}:rate=30:duration={duration_s}"]
    tmps = [out_dir / f"tmp_{i}.mp4" for i in range(count)]
    for i, tmp in enumerate(tmps):
        cmd += ["-map", "0", "-c:v", "libx264", "-preset", "ultrafast", "-pix_fmt", "yuv420p",
                "-movflags", "+faststart", "-metadata", f"title=stimulus {i}", str(tmp)]
    subprocess.run(cmd, check=True)
    out = []
    for tmp in tmps:
        data = tmp.read_bytes()
        sha = hashlib.sha256(data).hexdigest()
        tmp.replace(out_dir / f"{sha}.mp4")
        out.append((sha, len(data)))
    return out


#: the consent parts the server needs to serve a package that is not a pilot (study.manifest.model)
CONSENT = {"researcher": "Dr Ada Example", "contact": "ada@example.org", "approval": "ETH-2026-042"}


def write_package(root: Path, ffmpeg: str, *, clips: int = 8, duration_s: float = 1.0,
                  study_id: str = "b2f-test", main_trials: int = 8, catch_trials: int = 2,
                  instructed: bool = True, exclude_studies: tuple[str, ...] = (),
                  size: str = "320x160", posters: bool = False, texts: dict | None = None) -> Path:
    """Write the package into ``root`` (created); returns ``root``.

    ``clips`` main clips per experiment, each pair in both side orders; 2 step catch pairs plus an
    optional instructed catch pair (shared by both experiments); one practice video. ``posters``:
    a PNG of each video's first frame; ``texts``: the manifest's optional ``study.texts``
    (default: a consent with :data:`CONSENT`, so the server serves it; ``{}``: none).
    """
    texts = {"consent": dict(CONSENT)} if texts is None else texts
    videos = root / "videos"
    videos.mkdir(parents=True, exist_ok=True)
    width, height = (int(v) for v in size.split("x"))
    n_videos = 2 * clips * 2 + 2 * 2 + (2 if instructed else 0) + 1
    videos_made = iter(_encode(ffmpeg, videos, n_videos, duration_s, size))
    stimuli = []

    def stim(pair: str, experiment: str | None, kind: str, clip: str, method: str, baseline: str,
             side: str, **extra) -> None:
        sha, nbytes = next(videos_made)
        a, b = (method, baseline) if side == "A" else (baseline, method)
        stimuli.append({"id": sha, "pair": pair, "experiment": experiment, "kind": kind, "clip": clip,
                        "side_a": a, "side_b": b, "method_side": side, "baseline": baseline,
                        "file": f"videos/{sha}.mp4", "poster": None, "duration_s": duration_s,
                        "frames": round(duration_s * 30), "fps": 30, "width": width, "height": height,
                        "bytes": nbytes, "sha256": sha, **extra})

    names = [f"clip_{i}" for i in range(clips)]
    derangement = {c: names[(i + 1) % clips] for i, c in enumerate(names)}
    for exp in ("static", "misaligned"):
        for clip in names:
            for side in ("A", "B"):
                stim(f"{exp}:{clip}", exp, "main", clip, "aligned", exp, side)
    for i in range(2):
        for side in ("A", "B"):
            stim(f"catch:step_{i}", None, "catch", f"catch_{i}", "aligned", "step", side)
    if instructed:
        for side in ("A", "B"):
            expected = {"naturalness": "strongly_a" if side == "A" else "strongly_b"}
            stim("catch:instructed", None, "instructed", "catch_instr", "aligned", "instructed", side,
                 expected=expected)
    sha, nbytes = next(videos_made)
    if posters:
        (root / "posters").mkdir(exist_ok=True)
        for item in [*stimuli, {"sha256": sha}]:
            png = root / "posters" / f"{item['sha256']}.png"
            subprocess.run([ffmpeg, "-loglevel", "error", "-y", "-i", str(videos / f"{item['sha256']}.mp4"),
                            "-frames:v", "1", str(png)], check=True)
            item["poster"] = f"posters/{item['sha256']}.png"
    manifest = {
        "format": 1,
        "study": {
            "id": study_id, "title": "Character animation study (test)", "questions": QUESTIONS,
            "scale": SCALE,
            "presentation": {"main_trials": main_trials, "catch_trials": catch_trials, "seed": 1234,
                             "randomize_order": True, "randomize_sides": True},
            "platforms": {"prolific": {"completion_code": "C0MPLETE", "failed_check_code": "FA1LED"},
                          "mturk": {"reward": "1.50", "qualifications": {
                              "approval_rate": 95, "number_approved": 100, "locale": ["US", "GB"]}}},
            "exclude_studies": list(exclude_studies),
            **({"texts": texts} if texts else {}),
        },
        "experiments": [
            {"name": "static", "preset": "static", "method": "aligned", "baseline": "static",
             "clips": names, "derangement": None},
            {"name": "misaligned", "preset": "misaligned", "method": "aligned", "baseline": "misaligned",
             "clips": names, "derangement": derangement},
        ],
        "stimuli": stimuli,
        "practice": {"id": sha, "file": f"videos/{sha}.mp4",
                     "poster": f"posters/{sha}.png" if posters else None, "duration_s": duration_s,
                     "frames": round(duration_s * 30), "width": width, "height": height, "sha256": sha},
        "seeds": {"build": 0, "derangement": 7, "presentation": 1234},
        "versions": {"toolkit": "0.1.0"},
        "study_file": "# written by tests/study_package_factory.py\n",
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return root
