"""The checkpoints shipped in the package, by name: every command that takes a checkpoint path
also takes one of these names (``b2f evaluate --ckpt default``, a study's ``checkpoint = "default"``).

``default`` is the embedded B2F model (``b2f/data/default_b2f.pt``, ``docs/checkpoint.md``);
``captured`` the one fine-tuned on the shipped BEAT2 recording's captured face
(``b2f/data/captured_b2f.pt``), where it is shipped.
"""

from __future__ import annotations

from pathlib import Path

_DATA = Path(__file__).resolve().parents[1] / "data"
#: name -> file of the B2F checkpoints shipped in ``b2f/data``
EMBEDDED_B2F: dict[str, str] = {"default": "default_b2f.pt", "captured": "captured_b2f.pt"}
#: name -> file of the shipped FLAME -> ARKit converters
EMBEDDED_CONVERTERS: dict[str, str] = {"default": "default_arkit.pt"}


def _resolve(value: str | Path | None, table: dict[str, str], what: str) -> Path:
    if value is None:
        return _DATA / table["default"]
    name = str(value)
    if name in table and not Path(name).is_file():
        path = _DATA / table[name]
        if not path.is_file():
            raise FileNotFoundError(f"{name}: no embedded {what} of this name is shipped in this version ({path})")
        return path
    return Path(value)


def resolve_b2f_checkpoint(value: str | Path | None) -> Path:
    """The file of a B2F checkpoint argument: ``None`` or ``"default"`` -> the embedded default,
    another name of :data:`EMBEDDED_B2F` -> that file, anything else -> the path itself (a file of
    that name in the working folder wins over the name)."""
    return _resolve(value, EMBEDDED_B2F, "B2F checkpoint")


def resolve_converter(value: str | Path | None) -> Path:
    """The file of a converter argument (``None`` / ``"default"`` -> the embedded converter)."""
    return _resolve(value, EMBEDDED_CONVERTERS, "converter")


def embedded_name(path: str | Path | None) -> str | None:
    """The name of a shipped B2F checkpoint file (``None`` when ``path`` is not one)."""
    if path is None:
        return "default"
    p = Path(path).resolve()
    return next((n for n, f in EMBEDDED_B2F.items() if (_DATA / f).resolve() == p), None)


def embedded_file(filename: str) -> Path:
    """The path of a file shipped in ``b2f/data`` (one of the tables' values)."""
    return _DATA / filename
