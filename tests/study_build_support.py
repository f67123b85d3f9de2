"""Shared set-up of the stimulus-builder tests (issue 7)."""

from __future__ import annotations

from conftest import require


def require_default_models() -> None:
    """The builder tests use the embedded default B2F checkpoint and ARKit converter."""
    from b2f.arkit.converter import default_checkpoint_path
    from b2f.inference.face_generator import DEFAULT_CHECKPOINT

    for path in (DEFAULT_CHECKPOINT, default_checkpoint_path()):
        require(path.is_file(), f"embedded default checkpoint {path} is missing")
