"""Named style references shipped with the toolkit: a face to take a style from for anyone whose
own motion has none (a BVH or AMASS body carries no face).

A name works wherever a style reference is asked for: ``b2f generate --style happy``,
``b2f style embed --style happy``, a study's ``[style] reference = "happy"``. A file of the same
name in the working folder wins over the name.

**Adding one** (e.g. a captured BEAT2 face): put a file that
:func:`b2f.mocap.cache.load_face_clip` reads -- a Motion-X clip with its face, or a paired body +
face capture ``.npz`` -- under ``b2f/data/`` and add a :class:`StyleReference` line to
:data:`STYLE_REFERENCES` (name, file relative to ``b2f/data``, one line on what the face does,
where it comes from). ``b2f style list`` then shows it and ``tests/test_style_references.py``
checks that it loads and embeds.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

_DATA = Path(__file__).resolve().parents[1] / "data"


@dataclass(frozen=True)
class StyleReference:
    """One shipped reference: ``name``, ``file`` (relative to ``b2f/data``), ``description`` (what
    the face does), ``source`` (where it comes from; a file's licence beside it where needed)."""

    name: str
    file: str
    description: str
    source: str

    @property
    def path(self) -> Path:
        return _DATA / self.file


_SYNTHETIC = ("the synthetic world (b2f.synth, seed 0, 16 clips of 6 s): its first clip of this persona, "
              "face only (scripts/make_style_references.py)")
#: name -> shipped style reference (add a captured face here: see the module docstring)
STYLE_REFERENCES: dict[str, StyleReference] = {ref.name: ref for ref in (
    StyleReference("happy", "styles/happy.npz", "synthetic persona 'happy': smiling, cheeks and eyes squinted", _SYNTHETIC),
    StyleReference("sad", "styles/sad.npz", "synthetic persona 'sad': inner brows up, mouth corners down", _SYNTHETIC),
    StyleReference("surprised", "styles/surprised.npz", "synthetic persona 'surprised': eyes wide, brows up, jaw a little open",
                   _SYNTHETIC),
)}  # fmt: skip


def style_reference_path(name: str) -> Path:
    """The file of the shipped reference ``name``.

    Raises ``ValueError`` for an unknown name (naming the known ones) and ``FileNotFoundError``
    when its file is missing from this installation.
    """
    if name not in STYLE_REFERENCES:
        raise ValueError(f"unknown style reference {name!r}; shipped: {', '.join(STYLE_REFERENCES)}")
    path = STYLE_REFERENCES[name].path
    if not path.is_file():
        raise FileNotFoundError(f"{path}: the style reference {name!r} is not installed")
    return path


def resolve_style_source(value: str | Path) -> Path:
    """A style argument as a path: an existing file as it is, else a shipped reference's name ->
    its file, else the path itself (whose absence the caller reports)."""
    path = Path(value)
    if path.is_file() or str(value) not in STYLE_REFERENCES:
        return path
    return style_reference_path(str(value))
