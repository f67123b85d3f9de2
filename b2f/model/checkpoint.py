"""Single-file checkpoints: weights, config, normalization stats and a format version.

Layout (a ``torch.save`` of plain containers, loadable with ``weights_only=True``)::

    {"format": 1, "kind": "b2f" | "flame_to_arkit" | ..., "model": state_dict,
     "model_config": dict, "optimizer": state_dict | None, "step": int,
     "extra": dict (normalization stats, training info, ...), "toolkit_version": str}

Never a pickled module. Writing is atomic (temporary file + rename), so an interrupted save never
leaves a truncated checkpoint behind. :func:`model_from_checkpoint` rebuilds a B2F network from a
``kind="b2f"`` checkpoint (inference and evaluation load models through it, never through
training code).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from b2f import __version__
from b2f.model import B2F
from b2f.model.config import config_from_dict
from contracts.files import atomic_open

if TYPE_CHECKING:
    from b2f.model import B2F

FORMAT_VERSION = 1


def save_checkpoint(
    path: str | Path,
    *,
    kind: str,
    model: dict[str, torch.Tensor],
    model_config: dict[str, Any],
    optimizer: dict[str, Any] | None = None,
    step: int = 0,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint atomically and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT_VERSION,
        "kind": kind,
        "model": {k: v.detach().cpu() for k, v in model.items()},
        "model_config": dict(model_config),
        "optimizer": optimizer,
        "step": int(step),
        "extra": dict(extra or {}),
        "toolkit_version": __version__,
    }
    with atomic_open(path) as fh:
        torch.save(payload, fh)
    return path


def load_checkpoint(path: str | Path, kind: str | None = None) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises
    ------
    FileNotFoundError : the file does not exist.
    ValueError : the file is truncated, not a checkpoint, of another ``kind``, or of a newer
        format; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: checkpoint not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad file
        raise ValueError(f"{path}: not a readable checkpoint (truncated or wrong format: {exc.__class__.__name__})") from None
    if not isinstance(payload, dict) or "format" not in payload or "model" not in payload:
        raise ValueError(f"{path}: not a b2f-study checkpoint (no 'format'/'model' entries)")
    if payload["format"] > FORMAT_VERSION:
        raise ValueError(f"{path}: checkpoint format {payload['format']} is newer than this toolkit's ({FORMAT_VERSION})")
    if kind is not None and payload.get("kind") != kind:
        raise ValueError(f"{path}: checkpoint holds a {payload.get('kind')!r} model, expected {kind!r}")
    return payload


def model_from_checkpoint(path: str | Path, device: str = "cpu") -> tuple[B2F, dict]:
    """Rebuild a network from a ``kind="b2f"`` checkpoint; eval mode. Returns ``(model, payload)``."""
    ck = load_checkpoint(path, kind="b2f")
    try:
        cfg = config_from_dict(ck["model_config"])
    except TypeError as exc:
        raise ValueError(f"{path}: model_config does not fit this toolkit ({exc})") from None
    model = B2F(cfg)
    load_weights(model, ck, path)
    return model.to(device).eval(), ck


def load_weights(model, ck: dict, path: str | Path) -> None:
    """Load a loaded ``kind="b2f"`` checkpoint's state dict into ``model`` (an ``nn.Module``).

    Raises ``ValueError`` naming ``path`` when the weights do not fit the model's configuration.
    """
    try:
        model.load_state_dict(ck["model"])
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not fit the stored configuration ({str(exc)[:200]})") from None
