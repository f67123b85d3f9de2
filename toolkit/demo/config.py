"""The demo's sizes (:class:`DemoConfig`) and what it made (:class:`DemoResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def _default_checkpoint() -> Path:
    from b2f.inference.face_generator import DEFAULT_CHECKPOINT

    return DEFAULT_CHECKPOINT


@dataclass
class DemoConfig:
    """Sizes of the demo (the defaults finish in about 10 minutes on 2 CPU cores)."""

    out: Path
    seed: int = 0
    train_clips: int = 160
    clip_seconds: float = 10.0
    #: B2F: the shipped default fine-tuned on the demo's world for ``train_steps`` steps at
    #: ``finetune_lr`` (``init_from=None``: trained from scratch at the preset's rate)
    train_steps: int = 120
    train_batch: int = 16
    finetune_lr: float = 5e-4
    init_from: Path | None = field(default_factory=lambda: _default_checkpoint())
    arkit_steps: int = 1500
    study_clips: int = 4  # main clips per experiment
    stimulus_seconds: float = 4.0
    render_size: int = 320
    participants_per_experiment: int = 12
    catch_failers_per_experiment: int = 2
    workers: int = 2
    serve_port: int = 0  # 0 = a free port


@dataclass
class DemoResult:
    """Paths of what the demo made."""

    out: Path
    world: Path
    study_world: Path
    checkpoint: Path
    converter: Path
    evaluation: Path
    package: Path
    responses: Path
    report_dir: Path
    timings_s: dict[str, float] = field(default_factory=dict)
    simulation: dict[str, Any] = field(default_factory=dict)
    checks: list[dict[str, Any]] = field(default_factory=list)
    demo_report: Path | None = None
    audit: Path | None = None  # PKG/audit (b2f study audit)
    prediction: Path | None = None  # prediction.csv (b2f study predict)
