"""The study file (TOML) as dataclasses: what ``study.stimuli.study_file.load_study_config`` returns.

``docs/study_toml.md`` is the reference of every table and key; ``examples/study.toml`` is a
commented example. Every error is a ``ValueError`` naming the file, the table and the key; unknown
keys, unknown presets and unknown conditions are errors, never silently ignored. Relative paths are
resolved against the study file's folder.

This module reads only the TOML file and lists clip folders; loading clips and checkpoints is the
builder's job (``study.stimuli.builder``), which does it for every input before anything is rendered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from contracts.responses import SCALE_VALUES
from study.manifest.model import Presentation, Question, ScaleOption, StudyTexts
from study.manifest.platform_settings import PlatformSettings
from study.stimuli.parse_build import BuildSettings

#: conditions a side of a stimulus can show
CONDITIONS: tuple[str, ...] = ("aligned", "static", "misaligned", "step")
#: experiment presets -> (method condition, baseline condition): the paper's two experiments
PRESETS: dict[str, tuple[str, str]] = {
    "static": ("aligned", "static"),
    "misaligned": ("aligned", "misaligned"),
}
#: the paper's three questions (Perceptual Study section) — the defaults
DEFAULT_QUESTIONS: tuple[Question, ...] = (
    Question("naturalness", "Which character's animation looks more natural & realistic?"),
    Question("engagement", "Which character's animation is more engaging & immersive?"),
    Question("expressiveness", "Which character's emotions & intentions are expressed more clearly?"),
)
#: the paper's five-point scale ("Strongly A" ... "No difference" ... "Strongly B")
DEFAULT_SCALE_LABELS: tuple[str, ...] = (
    "Strongly A", "Slightly A", "No difference", "Slightly B", "Strongly B",
)
#: the default scale: the fixed values with the paper's labels
DEFAULT_SCALE: tuple[ScaleOption, ...] = tuple(
    ScaleOption(v, lab) for v, lab in zip(SCALE_VALUES, DEFAULT_SCALE_LABELS, strict=True)
)
DEFAULT_INSTRUCTION = "Attention check: for this video, please answer \u201c{label}\u201d to every question."
#: file suffixes of body clips found in a clip folder (Motion-X .npy, .npz with named keys or
#: AMASS .npz, .bvh; BVH and AMASS are imported on the fly, see docs/import.md)
CLIP_SUFFIXES: tuple[str, ...] = (".npy", ".npz", ".bvh")
#: ``[clips.import]`` values (b2f import-motion's --skeleton names, --units, --up)
IMPORT_SKELETONS: tuple[str, ...] = ("auto", "cmu", "bandai", "mixamo", "secondlife", "smplx")
IMPORT_UNITS: tuple[str, ...] = ("auto", "m", "cm", "inch", "mm", "cgspeed")
IMPORT_UP: tuple[str, ...] = ("auto", "y", "z")


@dataclass(frozen=True)
class StyleRef:
    """The facial style reference.

    ``kind`` is ``clip`` (a Motion-X clip's face, optionally frames ``[start, end)``, given by
    ``path`` or by ``clip_id`` of a clip in the pool), ``embedding`` (a saved style embedding file)
    or ``interpolate`` (``a`` and ``b`` mixed at ``ratio``: 0 = ``a``, 1 = ``b``).
    """

    kind: str
    path: Path | None = None
    clip_id: str | None = None
    frames: tuple[int, int] | None = None
    a: StyleRef | None = None
    b: StyleRef | None = None
    ratio: float | None = None

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description (paths as strings) for provenance."""
        if self.kind == "interpolate":
            return {"interpolate": {"a": self.a.describe(), "b": self.b.describe(), "ratio": self.ratio}}
        d: dict[str, Any] = {self.kind: str(self.path) if self.path else None}
        if self.clip_id is not None:
            d = {"clip_id": self.clip_id}
        if self.frames is not None:
            d["frames"] = list(self.frames)
        return d


@dataclass(frozen=True)
class ClipRef:
    """One body clip: its id (unique in the study) and file."""

    id: str
    path: Path


@dataclass(frozen=True)
class ClipImport:
    """``[clips.import]``: how ``.bvh`` / AMASS clips are imported (``b2f import-motion``'s options;
    ``skeleton`` is a name of :data:`IMPORT_SKELETONS` or a mapping TOML path, resolved)."""

    skeleton: str = "auto"
    units: str = "auto"
    up: str = "auto"


@dataclass(frozen=True)
class ClipsConfig:
    """Where the body clips come from and how they are trimmed.

    The *pool* is ``paths`` in the given order, or every clip file under ``directory`` sorted by
    relative path (shuffled with the study seed if ``select = "random"``), or a synthetic world
    (``synthetic_clips`` clips from seed ``synthetic_seed``) written into the package's cache.
    The first ``main`` clips of the pool are the main clips; catch, instructed and practice clips
    come after them unless given explicitly. ``.bvh`` and AMASS ``.npz`` clips are imported with
    ``import_options`` (cached in the package's ``.cache/imports``).
    """

    pool: tuple[ClipRef, ...] = ()
    directory: Path | None = None
    synthetic_clips: int | None = None
    synthetic_seed: int = 0
    synthetic_duration_s: float = 10.0
    main: int = 8
    select: str = "first"
    duration_s: float | None = 6.0
    offset_s: float = 0.0
    import_options: ClipImport = ClipImport()


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment: ``method`` vs ``baseline`` (conditions) on ``clips`` (ids; None = all main).

    ``derangement`` (explicit) or ``derangement_seed`` fix the misaligned pairing; ``style``
    overrides the study's style reference for this experiment's faces.
    """

    name: str
    preset: str | None
    method: str
    baseline: str
    clips: tuple[str, ...] | None = None
    derangement: dict[str, str] | None = None
    derangement_seed: int | None = None
    style: StyleRef | None = None
    #: ``pairwise`` (method vs baseline), ``tournament`` or ``appropriateness``
    #: (``study.stimuli.systems``); the two multi-system designs name their ``systems``
    design: str = "pairwise"
    systems: tuple[str, ...] = ()
    #: a multi-system experiment whose sides include a misaligned face (set once resolved)
    derange: bool = False

    @property
    def needs_derangement(self) -> bool:
        return self.derange or "misaligned" in (self.method, self.baseline)


@dataclass(frozen=True)
class SystemConfig:
    """``[systems.NAME]``: one face source of the multi-system designs (``study.stimuli.systems``).

    ``kind`` is ``checkpoint`` (a B2F checkpoint: ``checkpoint`` a path, ``None`` = the embedded
    default), ``ridge`` (the linear anchor fit on the clips of ``world``), ``static`` (the
    neutral face), ``truth`` (the clip's own face) or ``misaligned`` (system ``of``'s face
    generated from the derangement partner's body).
    """

    name: str
    kind: str
    checkpoint: Path | None = None
    world: Path | None = None
    of: str | None = None


@dataclass(frozen=True)
class CatchConfig:
    """Step-motion catches: the method condition vs ``step`` (pose held ``hold_frames`` frames)."""

    count: int = 2
    paths: tuple[ClipRef, ...] = ()
    hold_frames: int = 30
    #: the session ends after this many failed catch / instructed trials (``None``: never);
    #: written to the manifest as ``study.presentation.end_after_failures``
    end_after_failures: int | None = None


@dataclass(frozen=True)
class InstructedConfig:
    """Instructed-response catches: a visible instruction burned into the video asks for ``answer``."""

    enabled: bool = False
    count: int = 1
    paths: tuple[ClipRef, ...] = ()
    answer: str = "strongly_a"
    text: str | None = None
    baseline: str = "static"


@dataclass(frozen=True)
class PracticeConfig:
    """The practice trial (``aligned`` vs ``baseline`` on one clip, one side order; always built)."""

    path: ClipRef | None = None
    baseline: str = "static"


@dataclass(frozen=True)
class AuditConfig:
    """``[audit]``: the thresholds of the stimulus audit's flags (``docs/audit.md``; ARKit weights
    are 0..1, couplings are correlations, on-screen energies are grey levels per pixel per frame)."""

    #: a static-baseline pair is indistinguishable when the method side's face std exceeds the
    #: baseline's by less than this
    min_face_std_difference: float = 0.005
    #: ... and the two faces differ by less than this (``face_distance``: mean per-frame RMS of
    #: the ARKit difference; one weight of 51 held at 0.14 gives 0.02, a held smile 0.13)
    min_face_distance: float = 0.02
    #: a misaligned-baseline pair is indistinguishable when the method side's body-face coupling
    #: exceeds the baseline side's by less than this
    min_coupling_difference: float = 0.05
    #: a static (or step) side "moves" when its face std exceeds this
    static_max_face_std: float = 0.002
    #: a side whose face moves in the data is frozen on screen below this inset motion energy
    min_screen_energy: float = 0.02
    #: a catch pair's step side must have at least this many times the method side's pose jerk
    min_step_jerk_ratio: float = 3.0


@dataclass(frozen=True)
class ModelConfig:
    """B2F and converter checkpoints (``None`` = the embedded default), the device, and the
    captured faces' ARKit -> FLAME map (``arkit_map``: BEAT2's ``mat_final.npy``; a ``truth``
    side's ARKit weights are then its exact inverse, ``b2f.arkit.inverse``)."""

    checkpoint: Path | None = None
    converter: Path | None = None
    device: str = "cpu"
    arkit_map: Path | None = None


@dataclass(frozen=True)
class StudyConfig:
    """A whole parsed study file."""

    id: str
    title: str
    source_path: Path
    source_text: str
    style: StyleRef
    clips: ClipsConfig
    experiments: tuple[ExperimentConfig, ...]
    description: str = ""
    seed: int = 0
    model: ModelConfig = field(default_factory=ModelConfig)
    catch: CatchConfig = field(default_factory=CatchConfig)
    instructed: InstructedConfig = field(default_factory=InstructedConfig)
    practice: PracticeConfig = field(default_factory=PracticeConfig)
    questions: tuple[Question, ...] = DEFAULT_QUESTIONS
    scale: tuple[ScaleOption, ...] = DEFAULT_SCALE
    presentation: Presentation = field(default_factory=Presentation)
    platforms: PlatformSettings = field(default_factory=PlatformSettings)
    render: dict[str, Any] = field(default_factory=dict)
    exclude_studies: tuple[str, ...] = ()
    #: ``[study] pilot = true``: a pilot package (``study.manifest.model.StudyInfo.pilot``)
    pilot: bool = False
    audit: AuditConfig = field(default_factory=AuditConfig)
    texts: StudyTexts = field(default_factory=StudyTexts)
    #: ``[systems.NAME]`` face sources by name, plus the ``misaligned:<system>`` ones experiments use
    systems: dict[str, SystemConfig] = field(default_factory=dict)
    #: ``[build]``: the Dask scheduler and the shared video cache (``study.stimuli.parse_build``)
    build: BuildSettings = field(default_factory=BuildSettings)

    @property
    def base_dir(self) -> Path:
        return self.source_path.parent

    def instruction_text(self) -> str:
        """The instructed catch's visible text with the answer's label filled in."""
        label = dict((s.value, s.label) for s in self.scale)[self.instructed.answer]
        return (self.instructed.text or DEFAULT_INSTRUCTION).format(label=label)
