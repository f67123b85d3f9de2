"""Import the authors' B2F weights (github.com/jbok6825/B2F) into the ``faithful`` variant.

Python API::

    from b2f.official.weights import load_official_state_dict, official_to_model, import_official
    sd = load_official_state_dict("model_ours.pth")     # plain state dict or whole-module pickle
    model = official_to_model(sd)                        # B2F(faithful, paper), eval mode
    import_official("model_ours.pth", "ours.pt")         # -> a b2f-study checkpoint

Key mapping (OFFICIAL_B2F.md §12.1) is the explicit table :data:`KEY_MAP`; faces are permuted
once from the authors' ``[jaw 3, expr 50]`` to the internal ``[expr 50, jaw 3]`` order in the
four tensors that touch a face vector (the style encoder's first conv, the face-content input
projection, the output head's weight and bias), so the imported network works in internal order
and gives the authors' outputs up to that permutation. The ``pe`` buffers are checked against
our recomputed tables and dropped.

A whole-module pickle (``torch.save(model)``) is read without executing code by the toolkit's one
restricted unpickler (:func:`b2f.official.unpickler.read_module_state_dict`).
"""

from __future__ import annotations

import logging
import pickle
import re
from pathlib import Path

import torch

from b2f.model import B2F
from b2f.model.checkpoint import save_checkpoint
from b2f.model.config import make_config
from b2f.model.layers import same_positions
from b2f.motion.face import INTERNAL_FROM_OFFICIAL
from b2f.official.unpickler import read_module_state_dict

log = logging.getLogger(__name__)

#: (official key regex, our key template) — applied in order, first match wins
KEY_MAP: list[tuple[str, str]] = [
    (r"emotionEncoder\.encoder\.convs\.0\.conv\.(weight|bias)", r"style_encoder.block1.conv.\1"),
    (r"emotionEncoder\.encoder\.convs\.2\.(weight|bias)", r"style_encoder.block1.norm.\1"),
    (r"emotionEncoder\.encoder\.convs\.4\.conv\.(weight|bias)", r"style_encoder.block2.conv.\1"),
    (r"emotionEncoder\.encoder\.convs\.6\.(weight|bias)", r"style_encoder.block2.norm.\1"),
    (r"emotionEncoder\.encoder\.blocks\.0\.attention\.multi_head_attention\.(.+)", r"style_encoder.fft.attn.\1"),
    (r"emotionEncoder\.encoder\.blocks\.0\.attention\.layer_norm\.(weight|bias)", r"style_encoder.fft.attn_norm.\1"),
    (r"emotionEncoder\.encoder\.blocks\.0\.feed_forward\.convs\.0\.conv\.(weight|bias)", r"style_encoder.fft.ff1.\1"),
    (r"emotionEncoder\.encoder\.blocks\.0\.feed_forward\.convs\.2\.conv\.(weight|bias)", r"style_encoder.fft.ff2.\1"),
    (r"emotionEncoder\.encoder\.blocks\.0\.feed_forward\.layer_norm\.(weight|bias)", r"style_encoder.fft.ff_norm.\1"),
    (r"faceContentEncoder\.seqEncoder\.layers\.(\d+)\.(.+)", r"face_encoder.encoder.layers.\1.\2"),
    (r"faceContentEncoder\.output_projection\.(weight|bias)", r"face_encoder.out_proj.\1"),
    (r"bodyContentEncoder\.seqEncoder\.layers\.(\d+)\.(.+)", r"body_encoder.encoder.layers.\1.\2"),
    (r"bodyContentEncoder\.output_projection\.(weight|bias)", r"body_encoder.out_proj.\1"),
    (r"memory_projection_content\.(weight|bias)", r"generator.memory_proj.\1"),
    (r"decoder\.transformer_decoder\.layers\.(\d+)\.(.+)", r"generator.decoder.layers.\1.\2"),
    (r"bs_map_r\.(weight|bias)", r"generator.head.\1"),
    (r"bs_map_content_input\.(weight|bias)", r"face_encoder.in_proj.\1"),
]
#: official buffers that we recompute (checked, then dropped)
PE_KEYS = {"faceContentEncoder.pos_encoder.pe": "face_encoder",
           "bodyContentEncoder.pos_encoder.pe": "body_encoder"}

#: our keys whose face axis must be permuted: key -> axis
_FACE_AXES = {"style_encoder.block1.conv.weight": 1, "face_encoder.in_proj.weight": 1,
              "generator.head.weight": 0, "generator.head.bias": 0}


def official_config():
    """The configuration of the authors' released network (paper sizes, faithful variant)."""
    return make_config("paper", "faithful")


def map_official_key(key: str) -> str | None:
    """Our key for an official state-dict key (None for the recomputed ``pe`` buffers).

    Raises ``ValueError`` for a key not in the authors' layout.
    """
    if key in PE_KEYS:
        return None
    for pattern, template in KEY_MAP:
        if re.fullmatch(pattern, key):
            return re.sub(pattern, template, key)
    raise ValueError(f"unexpected key {key!r} (not in the authors' B2F layout)")


def convert_official_state_dict(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Authors' 242-key state dict -> our faithful-variant state dict (internal face order)."""
    perm = torch.tensor(INTERNAL_FROM_OFFICIAL)  # b2f.motion.face: the one order map
    out: dict[str, torch.Tensor] = {}
    for key, value in sd.items():
        ours = map_official_key(key)
        if ours is None:
            continue
        value = value.detach().to(torch.float32)
        if ours in _FACE_AXES:
            value = value.index_select(_FACE_AXES[ours], perm)
        out[ours] = value.contiguous()
    return out


def official_to_model(sd: dict[str, torch.Tensor]) -> B2F:
    """Build the faithful network from an official state dict; eval mode, float32.

    Raises ``ValueError`` if keys are missing or unexpected, shapes differ, or a stored ``pe``
    table differs from ours.
    """
    model = B2F(official_config())
    for key, module in PE_KEYS.items():
        if key in sd:
            ours = getattr(model, module).positions.pe
            theirs = sd[key].reshape(-1, ours.shape[1])[: ours.shape[0]]
            if not same_positions(ours[: theirs.shape[0]], theirs):
                raise ValueError(f"{key}: positional table differs from the recomputed one")
    converted = convert_official_state_dict(sd)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(converted))
    unexpected = sorted(set(converted) - set(expected))
    if missing or unexpected:
        raise ValueError(f"official state dict does not fit: missing {missing[:5]}, unexpected {unexpected[:5]}")
    for key, value in converted.items():
        if value.shape != expected[key].shape:
            raise ValueError(f"{key}: shape {tuple(value.shape)} != expected {tuple(expected[key].shape)}")
    model.load_state_dict(converted)
    return model.eval()


def load_official_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """Official state dict from a plain ``state_dict()`` file or a whole-module pickle.

    Tries ``torch.load(weights_only=True)`` first (plain state dicts, dicts holding one under
    ``state_dict`` / ``model``); falls back to the restricted reader for module pickles.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    if path.stat().st_size < 1024 and path.read_bytes().startswith(b"version https://git-lfs"):
        raise ValueError(f"{path}: is a Git LFS pointer, not the weights (fetch the LFS object)")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        obj = None
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad file
        raise ValueError(f"{path}: not a readable torch file ({exc.__class__.__name__})") from None
    if obj is None:
        try:
            return read_module_state_dict(path)
        except ValueError:
            raise
        except Exception as exc:  # noqa: BLE001
            raise ValueError(f"{path}: cannot read the module pickle ({exc})") from None
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    elif isinstance(obj, dict) and "model" in obj and isinstance(obj["model"], dict):
        obj = obj["model"]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise ValueError(f"{path}: does not hold a state dict")
    return dict(obj)


def import_official(src: str | Path, out: str | Path) -> Path:
    """Convert the authors' weights at ``src`` into a b2f-study checkpoint at ``out``."""
    sd = load_official_state_dict(src)
    model = official_to_model(sd)
    return save_checkpoint(out, kind="b2f", model=model.state_dict(), model_config=model.cfg.to_dict(),
                           extra={"source": str(src), "imported_from": "github.com/jbok6825/B2F"})

