"""A strict BVH (Biovision Hierarchy) reader.

Reads any channel order, 0-, 3- and 6-channel joints (position channels anywhere in the list) and
``End Site`` blocks. Every problem is one ``ValueError`` naming the file and the line: not a BVH
file, a malformed hierarchy, a truncated ``MOTION`` block, a frame with the wrong number of values,
a value that is not a number, NaN or inf.

Conventions of the parsed result:

* joints are in the order of the file (parents before children);
* a joint's local transform is ``T(offset, with position channels replacing their axis) @ R``,
  ``R = R_c1 @ R_c2 @ R_c3`` for rotation channels ``c1 c2 c3`` in file order (intrinsic
  rotations, degrees) -- the usual reading of BVH;
* the rest pose is the pose with every channel zero (bones along their ``OFFSET`` vectors).
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

_POSITION = {"xposition": 0, "yposition": 1, "zposition": 2}
_ROTATION = {"xrotation": "X", "yrotation": "Y", "zrotation": "Z"}


@dataclass(frozen=True)
class BvhJoint:
    """One joint of the hierarchy.

    Attributes
    ----------
    name : the joint name as written.
    parent : index of the parent joint, -1 for the root.
    offset : ``(3,)`` rest offset from the parent, file units.
    channels : channel names as written (``Xposition``, ``Zrotation``, ...).
    first_column : column of the first channel in a frame row.
    end_site : ``(3,)`` offset of the ``End Site``, if the joint has one.
    line : line number of the joint's ``ROOT``/``JOINT`` keyword.
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    first_column: int
    end_site: np.ndarray | None
    line: int

    @property
    def rotation_order(self) -> str:
        """Axes of the rotation channels in file order, e.g. ``"ZXY"`` (may be empty)."""
        return "".join(_ROTATION[c.lower()] for c in self.channels if c.lower() in _ROTATION)

    def rotation_columns(self) -> list[int]:
        return [self.first_column + i for i, c in enumerate(self.channels) if c.lower() in _ROTATION]

    def position_columns(self) -> list[tuple[int, int]]:
        """``(column, axis)`` of each position channel."""
        return [
            (self.first_column + i, _POSITION[c.lower()])
            for i, c in enumerate(self.channels)
            if c.lower() in _POSITION
        ]


@dataclass
class BvhMotion:
    """A parsed BVH file.

    Attributes
    ----------
    joints : the hierarchy, parents first.
    frames : ``(N, C)`` float64 channel values (degrees and file units).
    frame_time : seconds per frame.
    path : the file read.
    """

    joints: list[BvhJoint]
    frames: np.ndarray
    frame_time: float
    path: Path | None = None

    @property
    def fps(self) -> float:
        """``1 / frame_time``, snapped to a whole number within 0.01 % (``Frame Time`` is usually
        written with 6-7 decimals: 0.0083333 s is 120 fps)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 1e-4 * fps else fps

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @property
    def offsets(self) -> np.ndarray:
        """``(J, 3)`` rest offsets, file units."""
        return np.stack([j.offset for j in self.joints])


class _Tokens:
    """Whitespace tokens of the hierarchy with their line numbers."""

    def __init__(self, lines: list[str], where: str) -> None:
        self.items = [(tok, n) for n, text in enumerate(lines, 1) for tok in text.split()]
        self.pos = 0
        self.where = where

    def peek(self) -> tuple[str, int]:
        if self.pos >= len(self.items):
            last = self.items[-1][1] if self.items else 1
            raise ValueError(f"{self.where}: line {last}: hierarchy ends early (no MOTION block)")
        return self.items[self.pos]

    def next(self) -> tuple[str, int]:
        item = self.peek()
        self.pos += 1
        return item

    def expect(self, word: str) -> int:
        tok, line = self.next()
        if tok.lower() != word.lower():
            raise ValueError(f"{self.where}: line {line}: expected {word!r}, got {tok!r}")
        return line

    def floats(self, n: int, what: str) -> np.ndarray:
        vals = []
        for _ in range(n):
            tok, line = self.next()
            try:
                vals.append(float(tok))
            except ValueError:
                raise ValueError(f"{self.where}: line {line}: {what} value {tok!r} is not a number") from None
        arr = np.array(vals, dtype=np.float64)
        if not np.isfinite(arr).all():
            raise ValueError(f"{self.where}: line {line}: {what} contains NaN/inf")
        return arr

    def rest_of_line(self, line: int) -> list[str]:
        out = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line:
            out.append(self.items[self.pos][0])
            self.pos += 1
        return out


def _parse_joint(tok: _Tokens, joints: list[BvhJoint], parent: int, line: int, column: int) -> int:
    """Parse one ``ROOT``/``JOINT`` block (keyword already read); returns the next free column."""
    words = tok.rest_of_line(line)
    brace_on_line = bool(words) and words[-1] == "{"
    if brace_on_line:
        words = words[:-1]
    if not words:
        raise ValueError(f"{tok.where}: line {line}: joint without a name")
    name = " ".join(words)
    if not brace_on_line:
        tok.expect("{")
    tok.expect("OFFSET")
    offset = tok.floats(3, f"OFFSET of joint {name!r}")
    channels: tuple[str, ...] = ()
    if tok.peek()[0].upper() == "CHANNELS":
        _, cline = tok.next()
        n_tok, _ = tok.next()
        if not n_tok.isdigit():
            raise ValueError(f"{tok.where}: line {cline}: CHANNELS count {n_tok!r} is not a number")
        names = [tok.next()[0] for _ in range(int(n_tok))]
        bad = [c for c in names if c.lower() not in _POSITION and c.lower() not in _ROTATION]
        if bad:
            raise ValueError(f"{tok.where}: line {cline}: unknown channel {bad[0]!r} of joint {name!r}")
        channels = tuple(names)
    index = len(joints)
    joints.append(BvhJoint(name, parent, offset, channels, column, None, line))
    column += len(channels)
    while True:
        word, wline = tok.next()
        key = word.upper()
        if key == "}":
            return column
        if key == "JOINT":
            column = _parse_joint(tok, joints, index, wline, column)
        elif key == "END":
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            end = tok.floats(3, f"End Site OFFSET of joint {name!r}")
            tok.expect("}")
            j = joints[index]
            joints[index] = BvhJoint(j.name, j.parent, j.offset, j.channels, j.first_column, end, j.line)
        else:
            raise ValueError(f"{tok.where}: line {wline}: unexpected {word!r} in joint {name!r}")


def _read_text(path: Path) -> str:
    data = path.read_bytes()
    if b"\x00" in data[:4096]:
        raise ValueError(f"{path}: not a BVH file (binary data)")
    return data.decode("utf-8", errors="replace")


def _header_value(line_text: str, key: str, lineno: int, where: str) -> str:
    if not line_text.lower().startswith(key.lower()):
        raise ValueError(f"{where}: line {lineno}: expected '{key}', got {line_text.strip()[:40]!r}")
    return line_text[len(key) :].strip()


def _parse_frames(lines: list[str], first_line: int, n_frames: int, n_channels: int, where: str) -> np.ndarray:
    """``(n_frames, n_channels)`` from the data lines (blank lines skipped)."""
    rows: list[list[str]] = []
    numbers: list[int] = []
    for k, text in enumerate(lines):
        parts = text.split()
        if not parts:
            continue
        if len(rows) == n_frames:
            logger.warning("%s: line %d: data after the %d declared frames ignored", where, first_line + k, n_frames)
            break
        if len(parts) != n_channels:
            raise ValueError(
                f"{where}: line {first_line + k}: frame {len(rows)} has {len(parts)} values, "
                f"the hierarchy declares {n_channels} channels"
            )
        rows.append(parts)
        numbers.append(first_line + k)
    if len(rows) < n_frames:
        last = first_line + len(lines) - 1
        raise ValueError(
            f"{where}: line {last}: truncated MOTION block: 'Frames: {n_frames}' declared, {len(rows)} found"
        )
    try:
        frames = np.array(list(itertools.chain.from_iterable(rows)), dtype=np.float64)
    except ValueError:
        for row, lineno in zip(rows, numbers, strict=True):
            for v in row:
                try:
                    float(v)
                except ValueError:
                    raise ValueError(f"{where}: line {lineno}: value {v!r} is not a number") from None
        raise
    frames = frames.reshape(n_frames, n_channels)
    bad = ~np.isfinite(frames)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(f"{where}: line {numbers[r]}: frame {r} channel {c} is NaN/inf")
    return frames


def parse_bvh_text(text: str, where: str = "<bvh>") -> BvhMotion:
    """Parse BVH text; ``where`` names the source in error messages."""
    lines = text.splitlines()
    first = next((k for k, t in enumerate(lines) if t.strip()), None)
    if first is None or lines[first].split()[0].upper() != "HIERARCHY":
        shown = lines[first].strip()[:40] if first is not None else "an empty file"
        raise ValueError(f"{where}: not a BVH file (line {(first or 0) + 1} is {shown!r}, expected HIERARCHY)")
    motion_at = next((k for k, t in enumerate(lines) if t.strip().upper() == "MOTION"), None)
    if motion_at is None:
        raise ValueError(f"{where}: line {len(lines)}: no MOTION block")
    tok = _Tokens(lines[:motion_at], where)
    tok.expect("HIERARCHY")
    _, rline = tok.next() if tok.peek()[0].upper() == "ROOT" else (None, None)
    if rline is None:
        raise ValueError(f"{where}: line {tok.peek()[1]}: expected ROOT")
    joints: list[BvhJoint] = []
    n_channels = _parse_joint(tok, joints, -1, rline, 0)
    if tok.pos < len(tok.items):
        word, wline = tok.items[tok.pos]
        raise ValueError(f"{where}: line {wline}: unexpected {word!r} after the root joint (one skeleton per file)")
    k = motion_at + 1
    if k + 1 >= len(lines):
        raise ValueError(f"{where}: line {motion_at + 1}: truncated MOTION block (no 'Frames:'/'Frame Time:')")
    n_text = _header_value(lines[k].strip(), "Frames:", k + 1, where)
    dt_text = _header_value(lines[k + 1].strip(), "Frame Time:", k + 2, where)
    try:
        n_frames = int(n_text)
        frame_time = float(dt_text)
    except ValueError:
        raise ValueError(f"{where}: line {k + 1}: bad 'Frames:' {n_text!r} or 'Frame Time:' {dt_text!r}") from None
    if n_frames < 1:
        raise ValueError(f"{where}: line {k + 1}: 'Frames: {n_frames}': no motion")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise ValueError(f"{where}: line {k + 2}: 'Frame Time: {dt_text}' must be a positive number")
    frames = _parse_frames(lines[k + 2 :], k + 3, n_frames, n_channels, where)
    return BvhMotion(joints=joints, frames=frames, frame_time=frame_time)


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a ``.bvh`` file (see the module docstring for the conventions and errors)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such BVH file")
    motion = parse_bvh_text(_read_text(path), str(path))
    motion.path = path
    logger.info("%s: %d joints, %d frames at %.3g fps", path, len(motion.joints), len(motion.frames), motion.fps)
    return motion
