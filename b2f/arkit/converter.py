"""FLAME -> ARKit converter: the authors' mixture of experts and a plain-MLP baseline.

The MoE follows the authors' released forward (``OFFICIAL_B2F.md`` §9) so that their trained
weights (``flame_to_arkit_official.pt``) load under their key names (§12.2) and give their
outputs. It differs from the paper's description in two ways kept on purpose (see
``docs/converter.md``): the experts' *outputs* are blended (not their parameters), and the jaw is
multiplied by 100 inside ``forward``. Unlike the authors' code, ``forward`` never writes to the
caller's tensor.

Input ``(N, 103)`` = ``[FLAME expression 100, jaw axis-angle 3 (radians)]``; output ``(N, 51)``
ARKit weights in :data:`b2f.arkit.names.ARKIT_NAMES` order. The networks' outputs are raw (the
official ones reach slightly below 0); :class:`ArkitConverter`, which the stimulus builder, the
renderer and the exports use, clamps them to :data:`ARKIT_RANGE` in :func:`clamp_arkit`, the one
place an ARKit weight is clamped.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from b2f.arkit.names import N_ARKIT
from b2f.model.checkpoint import load_checkpoint
from b2f.model.embedded import resolve_converter
from b2f.official.unpickler import is_module_pickle, read_module_state_dict
from contracts.face import EXPR_DIM, FACE_DIM, expression_of, jaw_of

log = logging.getLogger(__name__)

N_FLAME = 103  # 100 expression + 3 jaw
N_FLAME_EXPR = 100
CHECKPOINT_KIND = "flame_to_arkit"
ARCHS = ("moe", "mlp")
#: the range of an ARKit blendshape weight (0 = rest, 1 = fully on)
ARKIT_RANGE: tuple[float, float] = (0.0, 1.0)


@dataclass
class ConverterConfig:
    """Sizes of a converter; the defaults are the authors' released network.

    ``arch`` picks the model: ``"moe"`` (the authors' mixture of experts) or ``"mlp"`` (a plain
    MLP baseline, ``mlp_hidden`` wide, for comparisons of similar parameter count).
    """

    arch: str = "moe"
    n_in: int = N_FLAME
    n_out: int = N_ARKIT
    jaw_scale: float = 100.0
    encoder_hidden: tuple[int, int] = (64, 32)
    gating_hidden: int = 128
    n_experts: int = 8
    expert_hidden: int = 128
    mlp_hidden: tuple[int, ...] = (496, 496)  # 325,427 parameters vs the MoE's 322,944
    bn_eps: float = 1e-5
    bn_momentum: float = 0.1

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise ValueError(f"unknown converter arch {self.arch!r}; expected one of {ARCHS}")
        self.encoder_hidden = tuple(self.encoder_hidden)
        self.mlp_hidden = tuple(self.mlp_hidden)


@dataclass
class ConverterOutput:
    """What the MoE computes for a batch of N rows."""

    arkit: torch.Tensor  # (N, 51) blended output
    gating_input: torch.Tensor  # (N, 32) input-encoder output
    gating_weights: torch.Tensor  # (N, E) softmax blend weights
    expert_outputs: torch.Tensor  # (E, N, 51)


def _scale_jaw(x: torch.Tensor, jaw_scale: float) -> torch.Tensor:
    """Return a copy of ``x (N, 103)`` with the jaw (last 3 columns) multiplied by ``jaw_scale``."""
    if x.ndim != 2 or x.shape[1] != N_FLAME:
        raise ValueError(f"converter input must be (N, {N_FLAME}), got {tuple(x.shape)}")
    scale = x.new_ones(N_FLAME)
    scale[N_FLAME_EXPR:] = jaw_scale
    return x * scale  # (N, 103), a new tensor: the caller's input is never modified


class GatingNetwork(nn.Module):
    """h (N, 32) -> softmax blend weights (N, E); weights stored input-dim first (x @ w)."""

    def __init__(self, n_in: int, n_hidden: int, n_experts: int, eps: float, momentum: float):
        super().__init__()
        self.w0 = nn.Parameter(torch.empty(n_in, n_hidden))
        self.w1 = nn.Parameter(torch.empty(n_hidden, n_hidden))
        self.w2 = nn.Parameter(torch.empty(n_hidden, n_experts))
        self.b0 = nn.Parameter(torch.zeros(1, n_hidden))
        self.b1 = nn.Parameter(torch.zeros(1, n_hidden))
        self.b2 = nn.Parameter(torch.zeros(1, n_experts))
        self.bn0 = nn.BatchNorm1d(n_hidden, eps=eps, momentum=momentum)
        self.bn1 = nn.BatchNorm1d(n_hidden, eps=eps, momentum=momentum)
        for w in (self.w0, self.w1, self.w2):
            nn.init.kaiming_uniform_(w.T, a=5**0.5)  # nn.Linear's default, on the (out, in) view

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        h = F.relu(self.bn0(h @ self.w0 + self.b0))  # (N, 128)
        h = F.relu(self.bn1(h @ self.w1 + self.b1))  # (N, 128)
        return torch.softmax(h @ self.w2 + self.b2, dim=-1)  # (N, E)


class ExpertBank(nn.Module):
    """E experts of 3 layers (in -> 128 -> 128 -> out) evaluated together.

    The two BatchNorms are shared by all experts: statistics are taken over the stacked E*N rows.
    """

    def __init__(self, n_experts: int, n_in: int, n_hidden: int, n_out: int, eps: float, momentum: float):
        super().__init__()
        self.w0 = nn.Parameter(torch.empty(n_experts, n_in, n_hidden))
        self.w1 = nn.Parameter(torch.empty(n_experts, n_hidden, n_hidden))
        self.w2 = nn.Parameter(torch.empty(n_experts, n_hidden, n_out))
        self.b0 = nn.Parameter(torch.zeros(n_experts, n_hidden))
        self.b1 = nn.Parameter(torch.zeros(n_experts, n_hidden))
        self.b2 = nn.Parameter(torch.zeros(n_experts, n_out))
        self.bn0 = nn.BatchNorm1d(n_hidden, eps=eps, momentum=momentum)
        self.bn1 = nn.BatchNorm1d(n_hidden, eps=eps, momentum=momentum)
        for w in (self.w0, self.w1, self.w2):
            for e in range(n_experts):
                nn.init.kaiming_uniform_(w.data[e].T, a=5**0.5)

    def _shared_bn(self, bn: nn.BatchNorm1d, h: torch.Tensor) -> torch.Tensor:
        e, n, c = h.shape
        return bn(h.reshape(e * n, c)).reshape(e, n, c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (N, in) -> expert outputs (E, N, out)."""
        h = torch.einsum("ni,eio->eno", x, self.w0) + self.b0[:, None]  # (E, N, 128)
        h = F.relu(self._shared_bn(self.bn0, h))
        h = torch.einsum("eni,eio->eno", h, self.w1) + self.b1[:, None]  # (E, N, 128)
        h = F.relu(self._shared_bn(self.bn1, h))
        return torch.einsum("eni,eio->eno", h, self.w2) + self.b2[:, None]  # (E, N, 51)


class FlameToArkit(nn.Module):
    """The authors' MoE converter, key names as in their checkpoint.

    ``layer1/bn1/layer2/bn2`` encode the jaw-scaled input to 32 numbers, ``gatingNN`` turns those
    into blend weights over 8 experts, ``generatorNN`` runs the experts on the jaw-scaled input
    and the outputs are blended.
    """

    def __init__(self, cfg: ConverterConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or ConverterConfig()
        h1, h2 = cfg.encoder_hidden
        self.layer1 = nn.Linear(cfg.n_in, h1)
        self.bn1 = nn.BatchNorm1d(h1, eps=cfg.bn_eps, momentum=cfg.bn_momentum)
        self.layer2 = nn.Linear(h1, h2)
        self.bn2 = nn.BatchNorm1d(h2, eps=cfg.bn_eps, momentum=cfg.bn_momentum)
        self.gatingNN = GatingNetwork(h2, cfg.gating_hidden, cfg.n_experts, cfg.bn_eps, cfg.bn_momentum)
        self.generatorNN = ExpertBank(
            cfg.n_experts, cfg.n_in, cfg.expert_hidden, cfg.n_out, cfg.bn_eps, cfg.bn_momentum
        )

    def explain(self, x: torch.Tensor) -> ConverterOutput:
        """Run the converter and keep the gating intermediates. x (N, 103) unscaled jaw."""
        xs = _scale_jaw(x, self.cfg.jaw_scale)  # (N, 103)
        h = F.relu(self.bn1(self.layer1(xs)))  # (N, 64)
        h = F.relu(self.bn2(self.layer2(h)))  # (N, 32)
        alpha = self.gatingNN(h)  # (N, E)
        experts = self.generatorNN(xs)  # (E, N, 51)
        y = torch.einsum("ne,eno->no", alpha, experts)  # (N, 51)
        return ConverterOutput(arkit=y, gating_input=h, gating_weights=alpha, expert_outputs=experts)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (N, 103) ``[expr 100, jaw 3]`` (jaw in radians, unscaled) -> ARKit (N, 51)."""
        return self.explain(x).arkit


class MlpConverter(nn.Module):
    """Plain-MLP baseline: jaw-scaled (N, 103) -> [Linear, BatchNorm, ReLU] x k -> Linear (N, 51)."""

    def __init__(self, cfg: ConverterConfig):
        super().__init__()
        self.cfg = cfg
        layers: list[nn.Module] = []
        n = cfg.n_in
        for width in cfg.mlp_hidden:
            layers += [nn.Linear(n, width), nn.BatchNorm1d(width, eps=cfg.bn_eps, momentum=cfg.bn_momentum), nn.ReLU()]
            n = width
        layers.append(nn.Linear(n, cfg.n_out))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(_scale_jaw(x, self.cfg.jaw_scale))  # (N, 51)


def build_converter(cfg: ConverterConfig) -> nn.Module:
    """Build the converter named by ``cfg.arch`` (``"moe"`` or ``"mlp"``)."""
    if cfg.arch == "moe":
        return FlameToArkit(cfg)
    if cfg.arch == "mlp":
        return MlpConverter(cfg)
    raise ValueError(f"unknown converter arch {cfg.arch!r}; expected one of {ARCHS}")


def count_parameters(model: nn.Module) -> int:
    """Number of trainable numbers (BatchNorm running statistics excluded)."""
    return sum(p.numel() for p in model.parameters())


# --------------------------------------------------------------------------------------------
# Loading the authors' weights


def _looks_like_state_dict(obj: Any) -> bool:
    return isinstance(obj, dict) and "generatorNN.w0" in obj and "gatingNN.w0" in obj


def load_official_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """Read the authors' converter weights from any of the forms they exist in.

    Accepts a plain state dict saved with ``torch.save``, a dict holding it under
    ``"state_dict"`` (``flame_to_arkit_official_io.pt``), or the authors' whole-module pickle
    (``flame_to_arkit_official.pt`` / ``model_arkit.pt``), which is read without running any of
    its code (:mod:`b2f.official.unpickler`).

    Raises
    ------
    FileNotFoundError : no such file.
    ValueError : the file holds no converter weights.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: converter weights not found")
    if is_module_pickle(path):
        state = read_module_state_dict(path)
    else:
        try:
            obj = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad file
            raise ValueError(f"{path}: not a readable converter file ({exc.__class__.__name__})") from None
        if isinstance(obj, dict) and _looks_like_state_dict(obj.get("state_dict")):
            state = obj["state_dict"]
        elif isinstance(obj, dict) and _looks_like_state_dict(obj.get("model")):
            state = obj["model"]
        else:
            state = obj
    if not _looks_like_state_dict(state):
        raise ValueError(f"{path}: holds no FLAME->ARKit converter weights (no generatorNN/gatingNN keys)")
    return {k: v for k, v in state.items() if isinstance(v, torch.Tensor)}


def load_official_converter(path: str | Path) -> FlameToArkit:
    """The authors' converter with their weights, in ``eval()`` mode (their pickle is in train mode).

    See :func:`load_official_state_dict` for the accepted files. Sizes are read from the weights.
    """
    state = load_official_state_dict(path)
    n_experts, n_in, hidden = state["generatorNN.w0"].shape
    cfg = ConverterConfig(
        arch="moe",
        n_in=n_in,
        n_out=state["generatorNN.w2"].shape[2],
        encoder_hidden=(state["layer1.weight"].shape[0], state["layer2.weight"].shape[0]),
        gating_hidden=state["gatingNN.w0"].shape[1],
        n_experts=n_experts,
        expert_hidden=hidden,
    )
    model = FlameToArkit(cfg)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{path}: converter weights do not fit the official layout: {exc}") from None
    return model.eval()


# --------------------------------------------------------------------------------------------
# High-level API used by the stimulus builder, the renderer and the exports


def clamp_arkit(weights: np.ndarray) -> np.ndarray:
    """ARKit weights ``(T, K)`` clamped to :data:`ARKIT_RANGE`, float32 (a new array)."""
    return np.clip(np.asarray(weights, dtype=np.float32), *ARKIT_RANGE)


def default_checkpoint_path() -> Path:
    """The embedded default converter shipped in the package (trained on the synthetic world)."""
    return Path(__file__).resolve().parents[1] / "data" / "default_arkit.pt"


def face53_to_flame103(face53: np.ndarray) -> np.ndarray:
    """``(T, 53) [expr 50, jaw 3]`` -> ``(T, 103) [expr 50, zeros 50, jaw 3]`` (float32).

    B2F's 50 expressions fill the first half of FLAME's 100, as the authors' export does (§8).
    """
    face53 = np.asarray(face53, dtype=np.float32)
    if face53.ndim != 2 or face53.shape[1] != FACE_DIM:
        raise ValueError(f"face must be (T, 53) [expr 50, jaw 3], got {face53.shape}")
    out = np.zeros((face53.shape[0], N_FLAME), dtype=np.float32)
    out[:, :EXPR_DIM] = expression_of(face53)
    out[:, N_FLAME_EXPR:] = jaw_of(face53)
    return out


class ArkitConverter:
    """A ready-to-use FLAME -> ARKit converter (eval mode, CPU, no gradients).

    Build it with :meth:`from_checkpoint`; call :meth:`convert` on a generated face.
    """

    def __init__(self, model: nn.Module, source: str, info: dict[str, Any] | None = None):
        self.model = model.eval()
        self.source = source
        self.info = dict(info or {})

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None) -> ArkitConverter:
        """Load a converter.

        Parameters
        ----------
        path : ``None`` for the embedded default (``b2f/data/default_arkit.pt``); a checkpoint
            written by ``b2f train-arkit``; or the authors' weights in any form accepted by
            :func:`load_official_state_dict`.
        """
        path = resolve_converter(path)  # None / "default": the embedded converter
        if not path.is_file():
            raise FileNotFoundError(f"{path}: converter checkpoint not found")
        if not is_module_pickle(path):
            try:
                payload = torch.load(path, map_location="cpu", weights_only=True)
            except Exception as exc:  # noqa: BLE001
                raise ValueError(f"{path}: not a readable converter checkpoint ({exc.__class__.__name__})") from None
            if isinstance(payload, dict) and "format" in payload and "kind" in payload:
                payload = load_checkpoint(path, kind=CHECKPOINT_KIND)
                cfg = ConverterConfig(**payload["model_config"])
                model = build_converter(cfg)
                model.load_state_dict(payload["model"])
                return cls(model, str(path), {"step": payload["step"], **payload.get("extra", {})})
        return cls(load_official_converter(path), str(path), {"official": True})

    @torch.no_grad()
    def convert_flame_raw(self, flame103: np.ndarray) -> np.ndarray:
        """``(T, 103) [expr 100, jaw 3]`` -> the network's raw ARKit ``(T, 51)`` float32 (may leave
        [0, 1] slightly; for diagnostics and the NPZ export's ``arkit_raw``)."""
        x = torch.as_tensor(np.asarray(flame103, dtype=np.float32))
        if x.ndim != 2 or x.shape[1] != N_FLAME:
            raise ValueError(f"FLAME input must be (T, {N_FLAME}), got {tuple(x.shape)}")
        if x.shape[0] == 0:
            return np.zeros((0, N_ARKIT), dtype=np.float32)
        return self.model(x).numpy().astype(np.float32, copy=False)

    def convert_flame(self, flame103: np.ndarray) -> np.ndarray:
        """``(T, 103) [expr 100, jaw 3]`` -> ARKit weights ``(T, 51)`` float32 in [0, 1]."""
        return clamp_arkit(self.convert_flame_raw(flame103))

    def convert_raw(self, face53: np.ndarray) -> np.ndarray:
        """Generated face ``(T, 53) [expr 50, jaw 3]`` -> the network's raw ARKit ``(T, 51)``."""
        return self.convert_flame_raw(face53_to_flame103(face53))

    def convert(self, face53: np.ndarray) -> np.ndarray:
        """Generated face ``(T, 53) [expr 50, jaw 3]`` -> ARKit weights ``(T, 51)`` in [0, 1]
        (:func:`clamp_arkit`): what the stimuli store, the renderer shows and the exports write."""
        return clamp_arkit(self.convert_raw(face53))

    def config(self) -> dict[str, Any]:
        """The model's configuration as plain data."""
        return asdict(self.model.cfg)
