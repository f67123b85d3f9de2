"""Configuration of the B2F model: one dataclass, two size presets, two variants, ablations.

* ``preset``: ``paper`` (the published sizes, OFFICIAL_B2F.md §2) or ``tiny`` (trains on 2 CPU
  cores in minutes).
* ``variant``: ``faithful`` reproduces the authors' released network (commit f85e7ed) exactly,
  bugs included, so their weights give their outputs; ``fixed`` (default) is the model the paper
  describes with those defects repaired. Each fix is a separate field so the docs can name it
  (``docs/model.md``, "Fixes").
* ``ablation``: the switches of the paper's Table 1, see :data:`ABLATIONS`.

Build with :func:`make_config`; a checkpoint stores ``dataclasses.asdict(cfg)`` and is rebuilt
with ``B2FConfig(**d)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from contracts.face import FACE_DIM

PRESETS = ("paper", "tiny")
VARIANTS = ("faithful", "fixed")


@dataclass
class B2FConfig:
    """Every size, switch and loss weight of a B2F model (defaults: ``paper`` / ``fixed``)."""

    preset: str = "paper"
    variant: str = "fixed"
    ablation: str = "none"
    # --- data widths
    face_dim: int = FACE_DIM
    body_dim: int = 144
    # --- style encoder E_s
    style_groups: int = 12  # D
    style_classes: int = 16  # K
    style_hidden: int = 256
    #: width of the second conv and the FFT block; 0 = D*K (the paper: the block outputs the
    #: logits directly). Otherwise a Linear maps the pooled vector to D*K logits (tiny preset).
    style_width: int = 0
    style_heads: int = 4
    style_conv_dropout: float = 0.2
    style_attn_dropout: float = 0.1
    style_kind: str = "gumbel"  # gumbel | vae | vq
    gumbel_tau_train: float = 0.7
    gumbel_tau_infer: float = 1e-6
    #: "argmax" (deterministic one-hots) or "sample" (authors': fresh Gumbel noise every call)
    style_infer_mode: str = "argmax"
    vq_codes: int = 64
    #: resting-face path (F20): the style code also carries the reference's resting face, the
    #: time-mean of the (standardised) reference, appended to the categorical code (the code is
    #: then ``D*K + face_dim`` wide); the generator adds it to its output through a learned
    #: ``face_dim x face_dim`` map initialised to the identity, so the head predicts how the face
    #: moves about the reference's resting face. False = the paper (and every older checkpoint)
    style_rest_face: bool = False
    # --- content encoders E_b, E_f
    content_dim: int = 512
    content_layers: int = 8
    content_heads: int = 4
    content_ff: int = 256
    content_dropout: float = 0.2
    face_content_width: int = 56  # 53 -> 56 so the width is divisible by the heads
    body_content_width: int = 144
    pe_max_len: int = 20000
    #: "time": position t added to frame t (fix); "batch_slot": pe[b] added to all frames of
    #: sample b, no temporal position (authors' bug, §2.2)
    content_positions: str = "time"
    # --- generator G
    #: width of the projected style embedding; 0 = no projection (authors' code, §2.3)
    style_proj_dim: int = 192
    decoder_heads: int = 4
    decoder_ff: int = 256
    decoder_layers: int = 1
    decoder_dropout: float = 0.1
    #: "time" (fix) or "batch" (authors' batch_first mismatch: attention across samples, §2.3)
    decoder_axis: str = "time"
    bias_period: int = 30
    bias_max_len: int = 3000
    #: streaming-exact causal model: 0 = off (encoders attend over the whole input). > 0: the streaming-exact causal model
    #: of the fixed family: E_b, E_f and the decoder attend only to the last ``causal_window``
    #: frames (themselves included), the content encoders take ALiBi biases instead of absolute
    #: positions, so a streamed frame needs only its own keys/values per layer (``b2f.model.stepper``)
    causal_window: int = 0
    # --- inputs
    normalize_body: bool = True
    #: bounded body input: > 0 bounds each standardised body feature to [-limit, limit], so a body far outside
    #: the training statistics (real motion on a synthetic-only model) cannot drive the network
    #: to saturation; 0 = unbounded (the paper, and checkpoints written before the option existed)
    body_z_limit: float = 0.0
    #: face standardisation: faces are standardised per coefficient (training mean/std) at every face input
    #: (E_f, E_s) and the generator predicts standardised faces; the reconstruction is measured
    #: in those units, so the loss balance does not depend on the dataset's units
    normalize_face: bool = True
    # --- losses (paper Eq. 1 and supplement §6)
    w_recon: float = 5.0
    w_align: float = 0.5
    w_consi_content: float = 0.5
    w_consi_style: float = 0.5
    w_cross_content: float = 0.1
    w_cross_style: float = 0.1
    #: 1000 in the paper (raw radians); 1 with ``normalize_face`` (the jaw in standard units)
    jaw_weight: float = 1.0
    kl_max: float = 0.3
    #: authors' argument slip: the KL schedule lands in the jaw slot, KL weight constant (§4)
    kl_in_jaw_slot: bool = False
    kl_constant: float = 0.5
    #: style consistency on the softmax probabilities (fix) instead of two noisy samples
    style_consistency_on_probs: bool = True
    #: consistency terms as critics: in the consistency and cross terms E_f and E_s act as fixed critics of the generated
    #: face (their weights get no gradient from these terms, the reference-side targets are
    #: detached), so the terms train the generator and cannot be met by collapsing the encoders
    critic_consistency: bool = True
    #: weight of the motion-amplitude term, ``mean over (sample, coefficient) of
    #: (std_t(generated) - std_t(truth))^2`` in standard units (with ``normalize_face``): the
    #: reconstruction MSE alone is minimised by a face that moves less than the truth (it shrinks
    #: towards the conditional mean); 0 = off (the paper's objective)
    w_motion: float = 0.0
    # --- training
    batch_size: int = 32
    lr: float = 1e-4
    #: learning-rate schedule of the fixed variant: linear warm-up over ``lr_warmup`` of the
    #: steps, then cosine decay to ``lr_final`` x lr ("constant" = the paper's constant rate;
    #: the faithful variant always uses the authors' warm restarts)
    lr_schedule: str = "cosine"
    lr_warmup: float = 0.05
    lr_final: float = 0.05
    weight_decay: float = 5e-5
    t_min: int = 60
    t_max: int = 90

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}; choose one of {PRESETS}")
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown variant {self.variant!r}; choose one of {VARIANTS}")
        if self.ablation not in ABLATIONS:
            raise ValueError(f"unknown ablation {self.ablation!r}; choose one of {tuple(ABLATIONS)}")
        if self.style_kind not in ("gumbel", "vae", "vq"):
            raise ValueError(f"unknown style_kind {self.style_kind!r}")
        if self.content_positions not in ("time", "batch_slot"):
            raise ValueError(f"unknown content_positions {self.content_positions!r}")
        if self.decoder_axis not in ("time", "batch"):
            raise ValueError(f"unknown decoder_axis {self.decoder_axis!r}")
        if self.lr_schedule not in ("cosine", "constant"):
            raise ValueError(f"unknown lr_schedule {self.lr_schedule!r}")
        if self.style_infer_mode not in ("argmax", "sample"):
            raise ValueError(f"unknown style_infer_mode {self.style_infer_mode!r}")
        if self.style_rest_face and self.faithful:
            raise ValueError("style_rest_face is an option of the fixed variant (the authors' network has no such path)")
        if self.w_motion < 0:
            raise ValueError(f"w_motion must be >= 0, got {self.w_motion}")
        if self.causal_window < 0:
            raise ValueError(f"causal_window must be >= 0, got {self.causal_window}")
        if self.causal_window and (self.decoder_axis != "time" or self.content_positions != "time"):
            raise ValueError("causal_window > 0 is an option of the fixed family (decoder_axis and "
                             "content_positions 'time')")
        for name in ("face_content_width", "body_content_width"):
            if getattr(self, name) % self.content_heads:
                raise ValueError(f"{name}={getattr(self, name)} is not divisible by content_heads")
        if self.decoder_dim % self.decoder_heads:
            raise ValueError(f"decoder width {self.decoder_dim} is not divisible by decoder_heads")

    @property
    def style_dim(self) -> int:
        """Width of the style embedding, ``D * K``."""
        return self.style_groups * self.style_classes

    @property
    def style_code_dim(self) -> int:
        """Width of the code the generator takes: ``D * K``, plus ``face_dim`` with the
        resting-face path (``style_rest_face``)."""
        return self.style_dim + (self.face_dim if self.style_rest_face else 0)

    @property
    def decoder_dim(self) -> int:
        """Decoder width: (projected) style + content."""
        return (self.style_proj_dim or self.style_code_dim) + self.content_dim

    @property
    def faithful(self) -> bool:
        return self.variant == "faithful"

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


#: the authors' released network and training recipe (OFFICIAL_B2F.md §2, §4, §5)
_FAITHFUL = dict(
    content_positions="batch_slot", decoder_axis="batch", style_proj_dim=0,
    gumbel_tau_train=1e-6, style_infer_mode="sample", normalize_body=False,
    normalize_face=False, jaw_weight=1000.0,
    w_consi_style=1.0, w_cross_style=0.5, kl_in_jaw_slot=True, style_consistency_on_probs=False, critic_consistency=False,
    batch_size=64,
)

#: tiny: a small network that learns the synthetic world in minutes on 2 CPU cores (lr 1e-3:
#: the paper's 1e-4 is for its size and 300 epochs)
_TINY = dict(
    style_hidden=64, style_width=64, content_dim=64, content_layers=2, content_ff=128,
    face_content_width=32, body_content_width=64, style_proj_dim=32, decoder_ff=128,
    pe_max_len=6000, bias_max_len=600, lr=2e-3, content_dropout=0.1,
)

#: Table 1 ablations -> config overrides ("none" = the full model)
ABLATIONS: dict[str, dict] = {
    "none": {},
    "no_align": {"w_align": 0.0},
    "no_cross": {"w_cross_content": 0.0, "w_cross_style": 0.0},
    "no_consi_cross": {"w_consi_content": 0.0, "w_consi_style": 0.0,
                       "w_cross_content": 0.0, "w_cross_style": 0.0},
    "smpl_pose_input": {"body_dim": 66, "body_content_width": 68},
    "vae_style": {"style_kind": "vae"},
    "vq_style": {"style_kind": "vq"},
}


#: fields added after checkpoints were first written, with the value that reproduces the networks
#: of those checkpoints (a stored ``model_config`` without them is rebuilt with these)
LEGACY_FIELDS: dict = {"normalize_face": False, "critic_consistency": False,
                       "lr_schedule": "constant", "lr_warmup": 0.0, "lr_final": 1.0,
                       "causal_window": 0, "w_motion": 0.0}


def config_from_dict(d: dict) -> B2FConfig:
    """Rebuild a stored ``asdict(B2FConfig)``; fields it predates take :data:`LEGACY_FIELDS`.

    Raises ``TypeError`` for a field this toolkit does not know.
    """
    return B2FConfig(**{**LEGACY_FIELDS, **d})


def make_config(preset: str = "paper", variant: str = "fixed", ablation: str = "none",
                **overrides) -> B2FConfig:
    """Build a :class:`B2FConfig` from a preset, a variant and an ablation name.

    Raises ``ValueError`` for an unknown preset, variant, ablation or field.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {PRESETS}")
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose one of {VARIANTS}")
    if ablation not in ABLATIONS:
        raise ValueError(f"unknown ablation {ablation!r}; choose one of {tuple(ABLATIONS)}")
    fields = {f.name for f in dataclasses.fields(B2FConfig)}
    unknown = set(overrides) - fields
    if unknown:
        raise ValueError(f"unknown config field(s): {sorted(unknown)}")
    values: dict = {"preset": preset, "variant": variant, "ablation": ablation}
    if preset == "tiny":
        values.update(_TINY)
    if variant == "faithful":
        values.update(_FAITHFUL)
    values.update(ABLATIONS[ablation])
    values.update(overrides)
    return B2FConfig(**values)
