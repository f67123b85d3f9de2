"""The study package manifest (``DIR/manifest.json``, format 1): its records and constants.

This is the contract between the stimulus builder (which writes it, ``study.manifest.writer``) and
the HIT server and the package check (which read it, ``study.manifest.reader``).
``docs/manifest.md`` is the reference of every field. Standard library only, so the web server can
use it without torch or pyrender.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
#: the participant texts a study may set (``study.texts``; Markdown, rendered safely by the server)
TEXT_KEYS: tuple[str, ...] = ("ad", "consent", "instructions", "debrief")
#: the parts of the consent text (``study.texts.consent``); ``text`` replaces the default body
CONSENT_KEYS: tuple[str, ...] = ("text", "researcher", "contact", "institution", "approval", "pay",
                                 "duration", "risks", "data_use", "withdrawal")
#: the consent parts without which participants cannot reach the researcher: the server (``b2f
#: study serve`` and gunicorn's ``create_app`` alike) and ``b2f study check`` refuse a package that
#: lacks one, unless it was built as a pilot (``[study] pilot = true``; :func:`consent_refusal`)
REQUIRED_CONSENT_KEYS: tuple[str, ...] = ("researcher", "contact", "approval")
#: ``{name}`` placeholders the server fills in every text (from the package and the consent parts)
TEXT_PLACEHOLDERS: tuple[str, ...] = ("title", "trials", "questions", "question_list", "minutes",
                                      "pay", "duration", "min_width", "min_height", "researcher",
                                      "contact", "institution", "approval")
#: ``clips.<id>.format`` values: a Motion-X clip read as is, or a BVH / AMASS file imported
CLIP_FORMATS = ("motionx", "bvh", "amass")

#: ``experiments[].design`` values (absent = ``pairwise``, the paper's method vs baseline)
DESIGNS: tuple[str, ...] = ("pairwise", "tournament", "appropriateness")
#: an appropriateness experiment's baseline side: ``misaligned:<system>``
MISALIGNED_PREFIX = "misaligned:"
#: the fields of a system's provenance record (``Manifest.systems[NAME]``, docs/manifest.md):
#: ``kind`` (a ``[systems.NAME] kind``) and, each a string or ``None`` where it does not apply,
#: the B2F checkpoint's sha256, the ARKit converter's sha256 (the file that turns the system's
#: faces into the character's blendshapes), the ridge anchor's world hash, the source of a
#: ``truth`` face, and the system a ``misaligned`` one borrows its faces from. A record may carry
#: more keys (readers ignore the ones they do not know, as everywhere in format 1).
SYSTEM_RECORD_KEYS: tuple[str, ...] = ("kind", "checkpoint_sha256", "converter_sha256", "ridge_world_hash",
                                       "face_source", "of")




@dataclass(frozen=True)
class Question:
    """One question asked after every video; ``id`` is the ``question`` column of responses."""

    id: str
    text: str


@dataclass(frozen=True)
class ScaleOption:
    """One button of the five-point scale: ``value`` (fixed, see ``SCALE_VALUES``) and its label."""

    value: str
    label: str


@dataclass(frozen=True)
class Presentation:
    """Per-participant presentation rules; the server draws each plan from ``seed``.

    ``catch_positions`` lists 1-based trial positions of the catch trials, or is ``None`` for
    random positions. ``instructed_trials`` instructed-response catches are shown in addition to
    ``catch_trials`` step catches (0 unless the study has instructed stimuli).
    """

    main_trials: int = 8
    catch_trials: int = 2
    seed: int = 1234
    randomize_order: bool = True
    randomize_sides: bool = True
    catch_positions: list[int] | None = None
    instructed_trials: int = 0
    #: an unfinished session can be resumed this many hours after it started (then it ends)
    resume_hours: float = 24.0
    #: end the session after this many failed catch / instructed trials (``None``: never)
    end_after_failures: int | None = None
    #: end the session at this many problem reports (``None``: reports never end it)
    end_after_problems: int | None = None

    @property
    def total_trials(self) -> int:
        return self.main_trials + self.catch_trials + self.instructed_trials


@dataclass(frozen=True)
class StudyTexts:
    """The study's own participant texts (Markdown with ``{placeholders}``); ``None`` or a missing
    consent part means the server's default."""

    ad: str | None = None
    instructions: str | None = None
    debrief: str | None = None
    consent: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Only the texts that are set (an empty dict when none is)."""
        out: dict[str, Any] = {k: getattr(self, k) for k in ("ad", "instructions", "debrief")
                               if getattr(self, k) is not None}
        if self.consent:
            out["consent"] = dict(self.consent)
        return out


def missing_consent_parts(texts: StudyTexts) -> list[str]:
    """The ``REQUIRED_CONSENT_KEYS`` that ``texts.consent`` leaves unset or blank, in that order."""
    return [k for k in REQUIRED_CONSENT_KEYS if not str(texts.consent.get(k) or "").strip()]


def consent_refusal(texts: StudyTexts) -> str | None:
    """Why a study with these texts may not be launched (one line, ``None`` when its consent names
    the researcher, a contact and the approval). A pilot package (``StudyInfo.pilot``) may still be
    served: the server logs this as a warning instead of refusing."""
    missing = missing_consent_parts(texts)
    if not missing:
        return None
    return (f"[texts.consent] lacks {', '.join(missing)}: participants could not reach the researcher; "
            "set them in the study TOML and rebuild, or build the package as a pilot ([study] pilot = true)")


@dataclass(frozen=True)
class StudyInfo:
    """The study's identity, questions, scale, presentation rules and platform settings.

    ``exclude_studies`` lists ids of other studies whose participants may not take this one.
    ``platforms`` is ``{"prolific": {...}, "mturk": {...}}`` with only the configured platforms;
    see ``docs/study_toml.md`` for their keys.
    """

    id: str
    title: str
    questions: list[Question]
    scale: list[ScaleOption]
    presentation: Presentation
    platforms: dict[str, dict[str, Any]] = field(default_factory=dict)
    description: str = ""
    exclude_studies: list[str] = field(default_factory=list)
    texts: StudyTexts = field(default_factory=StudyTexts)
    #: built as a pilot (``[study] pilot = true``): served with an incomplete consent (a warning),
    #: every participant flagged pilot (left out of ``b2f study export``)
    pilot: bool = False


@dataclass(frozen=True)
class Experiment:
    """One between-participants experiment: the method condition against one baseline condition.

    ``derangement`` maps each clip to the clip whose face it borrows (``misaligned`` baselines),
    else ``None``.
    """

    name: str
    preset: str | None
    method: str
    baseline: str
    clips: list[str]
    derangement: dict[str, str] | None = None
    #: multi-system designs (optional keys): ``tournament`` or ``appropriateness`` with the
    #: ``systems`` compared (absent = the paper's method vs baseline; docs/manifest.md)
    design: str | None = None
    systems: list[str] | None = None


@dataclass(frozen=True)
class Stimulus:
    """One side-by-side video. Every ``pair`` exists twice: ``method_side`` ``A`` and ``B``.

    ``experiment`` is ``None`` for catch stimuli shared by all experiments. ``expected`` (only for
    kind ``instructed``) maps question id to the response the burned-in instruction asks for;
    ``instruction`` is that visible text.
    """

    id: str
    pair: str
    experiment: str | None
    kind: str
    clip: str
    side_a: str
    side_b: str
    method_side: str
    baseline: str
    file: str
    poster: str | None
    duration_s: float
    frames: int
    fps: int
    width: int
    height: int
    bytes: int
    sha256: str
    expected: dict[str, str] | None = None
    instruction: str | None = None


@dataclass(frozen=True)
class Practice:
    """The practice trial shown once after the instructions (never analysed)."""

    id: str
    file: str
    poster: str | None
    duration_s: float
    frames: int
    width: int
    height: int
    sha256: str
    fps: int = 30
    bytes: int = 0


@dataclass(frozen=True)
class ClipRecord:
    """Where one body clip came from (``clips.<id>``, an optional format-1 extension).

    ``source`` is the clip file as the build read it (relative to the study file's folder when
    inside it, else absolute), ``sha256`` its content hash, ``format`` one of
    :data:`CLIP_FORMATS`; ``import_options`` (``bvh`` / ``amass`` only) the importer's options
    and version (``skeleton``, ``units``, ``up``, ``importer_version``); ``ood`` how far the
    clip's body lies outside the checkpoint's training bodies (``share`` of feature values beyond
    4 sigma, ``max_z``, ``worst_feature``; :mod:`b2f.inference.ood`), when the build could tell.
    """

    source: str
    sha256: str
    format: str = "motionx"
    import_options: dict[str, Any] | None = None
    ood: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"source": self.source, "sha256": self.sha256, "format": self.format}
        if self.import_options is not None:
            d["import"] = dict(self.import_options)
        if self.ood is not None:
            d["ood"] = dict(self.ood)
        return d


@dataclass(frozen=True)
class Manifest:
    """The whole manifest. ``contact_sheet``, ``built_at`` and ``clips`` (clip id ->
    :class:`ClipRecord`) are optional format-1 extensions."""

    study: StudyInfo
    experiments: list[Experiment]
    stimuli: list[Stimulus]
    practice: Practice | None
    seeds: dict[str, int]
    versions: dict[str, str]
    study_file: str
    format: int = FORMAT_VERSION
    contact_sheet: str | None = None
    built_at: str | None = None
    clips: dict[str, ClipRecord] | None = None
    #: the character the stimuli show (``[render] character``): ``file``, ``sha256`` (of the
    #: file, ``+`` its mapping TOML's), ``skeleton``, ``arkit_found`` / ``arkit_missing`` counts
    character: dict[str, Any] | None = None
    #: provenance of every ``[systems.NAME]`` a multi-system experiment compares: name -> a record
    #: with :data:`SYSTEM_RECORD_KEYS` (``None``: a package built before the record existed)
    systems: dict[str, dict[str, Any]] | None = None

    # --- lookups used by the server and the check ---------------------------------------------
    def experiment(self, name: str) -> Experiment:
        """The experiment called ``name`` (``KeyError`` if there is none)."""
        for exp in self.experiments:
            if exp.name == name:
                return exp
        raise KeyError(name)

    def stimulus(self, stimulus_id: str) -> Stimulus:
        """The stimulus with id ``stimulus_id`` (``KeyError`` if there is none)."""
        for stim in self.stimuli:
            if stim.id == stimulus_id:
                return stim
        raise KeyError(stimulus_id)

    def stimuli_for(self, experiment: str, kind: str = "main") -> list[Stimulus]:
        """Stimuli of ``kind`` a participant of ``experiment`` can see (shared catches included)."""
        return [
            s
            for s in self.stimuli
            if s.kind == kind and (s.experiment == experiment or s.experiment is None)
        ]

    def pairs(self, experiment: str, kind: str = "main") -> dict[str, dict[str, Stimulus]]:
        """``{pair: {"A": stimulus with method on A, "B": ...}}`` for one experiment and kind."""
        out: dict[str, dict[str, Stimulus]] = {}
        for stim in self.stimuli_for(experiment, kind):
            out.setdefault(stim.pair, {})[stim.method_side] = stim
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dictionary (key order as in ``docs/manifest.md``)."""
        d = asdict(self)
        out: dict[str, Any] = {"format": d.pop("format")}
        out.update(d)
        for key in ("contact_sheet", "built_at", "clips", "character", "systems"):
            if out[key] is None:
                del out[key]
        if self.clips is not None:
            out["clips"] = {cid: rec.to_dict() for cid, rec in self.clips.items()}
        texts = self.study.texts.to_dict()
        if texts:  # optional: absent when the study sets none (older readers never see it)
            out["study"]["texts"] = texts
        else:
            del out["study"]["texts"]
        if not self.study.pilot:  # optional: only a pilot package has it
            del out["study"]["pilot"]
        for stim in out["stimuli"]:
            for key in ("expected", "instruction"):
                if stim[key] is None:
                    del stim[key]
        for exp in out["experiments"]:
            for key in ("design", "systems"):
                if exp[key] is None:
                    del exp[key]
        return out



def derangement_problem(derangement: Mapping[str, str], clips: Iterable[str]) -> str | None:
    """Why ``derangement`` is not a fixed-point-free permutation of ``clips`` (``None`` if it is)."""
    clips = list(clips)
    if set(derangement) != set(clips):
        return f"keys {sorted(derangement)} are not the experiment's clips {sorted(clips)}"
    if sorted(derangement.values()) != sorted(clips):
        return "values are not a permutation of the clips"
    fixed = [c for c, d in derangement.items() if c == d]
    if fixed:
        return f"clip {fixed[0]!r} is paired with itself (a derangement has no fixed point)"
    return None


