"""Fine-tuning a checkpoint without the resting-face path (F20) into a model with it.

The F20 model differs from the checkpoint's in two places: the style projection reads 53 more
inputs (the reference's resting face, after the categorical code) and ``rest_map`` adds them to
the head's output. :func:`graft_rest_face` copies every weight the two share, gives the new
projection columns and ``rest_map`` zeros, so the grafted model computes exactly the checkpoint's
faces at step 0 and fine-tuning learns how much of the reference's resting face to carry.
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch

log = logging.getLogger(__name__)

_PROJ = "generator.style_proj.weight"
_REST = ("generator.rest_map.weight", "generator.rest_map.bias")


def can_graft_rest_face(ck: dict, model: torch.nn.Module) -> bool:
    """Whether ``ck`` (a loaded checkpoint) lacks the resting-face path that ``model`` has."""
    return bool(getattr(model.cfg, "style_rest_face", False)) and not ck["model_config"].get("style_rest_face")


def graft_rest_face(model: torch.nn.Module, ck: dict, path: str | Path) -> None:
    """Load ``ck``'s weights into the F20 ``model``: shared weights copied, the new inputs of the
    style projection and ``rest_map`` zero (the checkpoint's function unchanged).

    Raises ``ValueError`` naming ``path`` when anything else differs."""
    state = {k: v.clone() for k, v in ck["model"].items()}
    own = model.state_dict()
    if _PROJ not in state or _PROJ not in own:
        raise ValueError(f"{path}: no style projection to graft the resting-face path onto (style_proj_dim = 0)")
    old, new = state[_PROJ], own[_PROJ]
    if old.shape[0] != new.shape[0] or new.shape[1] - old.shape[1] != model.cfg.face_dim:
        raise ValueError(f"{path}: style projection {tuple(old.shape)} cannot grow to {tuple(new.shape)}")
    proj = torch.zeros_like(new)
    proj[:, : old.shape[1]] = old
    state[_PROJ] = proj
    for key in _REST:
        state[key] = torch.zeros_like(own[key])
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not fit the resting-face model ({str(exc)[:200]})") from None
    log.info("%s: resting-face path grafted on (new style inputs and rest_map start at zero)", path)
