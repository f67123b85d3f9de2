"""BEAT2 / BEAT-X (EMAGE, CVPR 2024) as a data set: its folder layout, split and speakers.

A BEAT2 root holds ``smplxflame_30/<id>.npz`` (SMPL-X body + FLAME face at 30 fps, read by
:mod:`b2f.mocap.amass` with the face) and ``train_test_split.csv`` (columns ``id`` and ``type``:
``train``, ``val``, ``test`` or ``additional``). A recording id is
``<speaker id>_<speaker name>_<session>_<start>_<end>`` (``2_scott_0_1_1``); windows cut by
:func:`write_windows` append ``_w<k>``. Every consumer (``b2f train/evaluate --data``, a
study's ``[clips] directory``) reads the root as it is: no copy step.
"""

from __future__ import annotations

import csv
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contracts.files import atomic_open, atomic_write_text

logger = logging.getLogger(__name__)

MOTION_DIR = "smplxflame_30"
SPLIT_FILE = "train_test_split.csv"
SPLIT_TYPES = ("train", "val", "test", "additional")
_ID = re.compile(r"^(?P<speaker>\d+)_(?P<name>[A-Za-z]+)_(?P<rest>.+)$")


@dataclass(frozen=True)
class Beat2Id:
    """A BEAT2 recording id's parts: ``speaker`` (the number), ``name``, and the recording
    (the id without a window suffix)."""

    id: str
    speaker: int
    name: str
    recording: str


def parse_id(stem: str) -> Beat2Id:
    """The parts of a BEAT2 file stem; ``ValueError`` for a stem not of BEAT2's form."""
    m = _ID.match(stem)
    if m is None:
        raise ValueError(f"{stem!r} is not a BEAT2 id (<speaker id>_<name>_<session>_<start>_<end>)")
    recording = re.sub(r"_w\d+$", "", stem)
    return Beat2Id(stem, int(m["speaker"]), m["name"], recording)


def is_beat2_root(root: str | Path) -> bool:
    """Whether ``root`` is a BEAT2 folder (it holds ``smplxflame_30/``)."""
    return (Path(root) / MOTION_DIR).is_dir()


def read_split(root: str | Path) -> dict[str, str]:
    """``id -> type`` from ``root/train_test_split.csv`` (empty when the file is absent).

    Raises ``ValueError`` naming the file for missing columns or an unknown type.
    """
    path = Path(root) / SPLIT_FILE
    if not path.is_file():
        return {}
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if not reader.fieldnames or not {"id", "type"} <= set(reader.fieldnames):
            raise ValueError(f"{path}: needs columns 'id' and 'type', got {reader.fieldnames}")
        split = {}
        for line, row in enumerate(reader, start=2):
            kind = (row["type"] or "").strip()
            if kind not in SPLIT_TYPES:
                raise ValueError(f"{path}: line {line}: type {kind!r} is not one of {', '.join(SPLIT_TYPES)}")
            split[(row["id"] or "").strip()] = kind
    return split


def heldout_names(root: str | Path, names: list[str], by: str = "split",
                  holdout: tuple[str, ...] = ()) -> set[str]:
    """The clip names of a BEAT2 root that are held out.

    ``by``: ``split`` (``train_test_split.csv``: ``val`` and ``test`` held out; a window takes its
    recording's type), ``speaker`` (the speakers ``holdout`` names, ids or names) or ``recording``
    (the recordings ``holdout`` names). Raises ``ValueError`` for a name not of BEAT2's form or an
    unknown ``by``.
    """
    ids = [parse_id(n) for n in names]
    if by == "split":
        split = read_split(root)
        if not split:
            raise ValueError(f"{Path(root) / SPLIT_FILE}: not found (hold out by speaker or recording instead)")
        return {i.id for i in ids if split.get(i.id, split.get(i.recording)) in ("val", "test")}
    if by == "speaker":
        want = set(holdout)
        return {i.id for i in ids if str(i.speaker) in want or i.name in want}
    if by == "recording":
        return {i.id for i in ids if i.recording in set(holdout)}
    raise ValueError(f"unknown BEAT2 hold-out {by!r}: use split, speaker or recording")


def write_windows(src: str | Path, out_root: str | Path, seconds: float = 8.0,
                  test_fraction: float = 0.25) -> list[str]:
    """Cut one BEAT2 recording into windows of ``seconds`` as a BEAT2 root ``out_root``.

    Each window is a BEAT2 ``.npz`` (every key of the source, the per-frame ones sliced) named
    ``<id>_w<k>``; ``train_test_split.csv`` marks the windows of the last ``test_fraction`` of the
    recording ``test`` (the rest ``train``), so held-out windows never overlap training frames.
    Returns the window ids. Raises ``FileExistsError`` when ``out_root`` already holds windows.
    """
    src, out_root = Path(src), Path(out_root)
    ident = parse_id(src.stem)
    motion = out_root / MOTION_DIR
    if motion.exists() and any(motion.iterdir()):
        raise FileExistsError(f"{motion}: already holds recordings")
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test fraction must be in (0, 1), got {test_fraction}")
    with np.load(src, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    if "poses" not in data:
        raise ValueError(f"{src}: not a BEAT2 smplxflame_30 file (no 'poses')")
    n = data["poses"].shape[0]
    fps = float(np.asarray(data.get("mocap_frame_rate", 30)).item())
    size = int(round(seconds * fps))
    first_test = int(round(n * (1.0 - test_fraction)))
    if size < 2 or size > first_test:
        raise ValueError(f"{src}: windows of {seconds:g} s do not fit {n} frames with {test_fraction:.0%} held out")
    motion.mkdir(parents=True, exist_ok=True)
    rows, ids = [], []
    starts = [("train", s) for s in range(0, first_test - size + 1, size)]
    starts += [("test", s) for s in range(first_test, n - size + 1, size)]
    for k, (kind, s) in enumerate(starts):
        wid = f"{ident.recording}_w{k:02d}"
        part = {key: (v[s:s + size] if v.ndim >= 1 and v.shape[0] == n else v) for key, v in data.items()}
        with atomic_open(motion / f"{wid}.npz") as fh:
            np.savez(fh, **part)
        rows.append(f"{wid},{kind}")
        ids.append(wid)
    atomic_write_text(out_root / SPLIT_FILE, "id,type\n" + "\n".join(rows) + "\n")
    logger.info("%s: %d windows of %d frames in %s (%d test)", src, len(ids), size, out_root,
                sum(r.endswith(",test") for r in rows))
    return ids
