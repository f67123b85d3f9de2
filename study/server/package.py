"""Read a built study package (``DIR/manifest.json``, format 1) into small typed records.

The server reads only what it serves: the study's questions and scale, the presentation rules,
the experiments and every stimulus (docs/architecture.md, "manifest.json (format 1)"). It does not
import the stimulus builder, so the web side never pulls in torch or pyrender.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MANIFEST_FORMAT = 1
KINDS = ("main", "catch", "instructed")
_SAFE_FILE = re.compile(r"^(videos|posters)/[A-Za-z0-9_.-]+\.(mp4|png|jpg|webm)$")


@dataclass(frozen=True)
class Question:
    id: str
    text: str


@dataclass(frozen=True)
class ScalePoint:
    value: str
    label: str


@dataclass(frozen=True)
class Presentation:
    main_trials: int = 8
    catch_trials: int = 2
    seed: int = 0
    randomize_order: bool = True
    randomize_sides: bool = True


@dataclass(frozen=True)
class Experiment:
    name: str
    method: str
    baseline: str
    clips: tuple[str, ...]


@dataclass(frozen=True)
class Stimulus:
    id: str
    pair: str
    experiment: str | None
    kind: str
    clip: str
    method_side: str
    baseline: str
    file: str
    poster: str | None
    duration_s: float
    width: int
    height: int
    expected: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Package:
    """A study package as the server sees it."""

    root: Path
    study_id: str
    title: str
    questions: tuple[Question, ...]
    scale: tuple[ScalePoint, ...]
    presentation: Presentation
    platforms: dict[str, Any]
    experiments: tuple[Experiment, ...]
    stimuli: dict[str, Stimulus]
    practice: Stimulus
    exclude_studies: tuple[str, ...] = ()

    @property
    def question_ids(self) -> tuple[str, ...]:
        return tuple(q.id for q in self.questions)

    @property
    def scale_values(self) -> tuple[str, ...]:
        return tuple(s.value for s in self.scale)

    def experiment(self, name: str) -> Experiment:
        for exp in self.experiments:
            if exp.name == name:
                return exp
        raise ValueError(f"{self.root / 'manifest.json'}: unknown experiment {name!r}")

    def max_width(self) -> int:
        return max(s.width for s in [*self.stimuli.values(), self.practice])

    def max_height(self) -> int:
        return max(s.height for s in [*self.stimuli.values(), self.practice])


def _stimulus(raw: dict[str, Any], where: str) -> Stimulus:
    try:
        file = str(raw["file"])
        if not _SAFE_FILE.match(file):
            raise ValueError(f"{where}: file {file!r} is not videos/<name>.mp4")
        return Stimulus(
            id=str(raw["id"]),
            pair=str(raw.get("pair", raw["id"])),
            experiment=raw.get("experiment"),
            kind=str(raw.get("kind", "practice")),
            clip=str(raw.get("clip", "")),
            method_side=str(raw.get("method_side", "A")),
            baseline=str(raw.get("baseline", "")),
            file=file,
            poster=raw.get("poster"),
            duration_s=float(raw["duration_s"]),
            width=int(raw["width"]),
            height=int(raw["height"]),
            expected=dict(raw.get("expected") or {}),
        )
    except KeyError as exc:
        raise ValueError(f"{where}: missing field {exc.args[0]!r}") from None


def load_package(package_dir: str | Path) -> Package:
    """Read and check ``package_dir/manifest.json``.

    Raises
    ------
    FileNotFoundError : the folder, the manifest or a listed video is missing.
    ValueError : the manifest is malformed (the message names the field).
    """
    root = Path(package_dir).resolve()
    path = root / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no manifest.json (is {root} a built study package?)")
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if raw.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{path}: format {raw.get('format')!r}, expected {MANIFEST_FORMAT}")
    study = raw.get("study") or {}
    for key in ("id", "questions", "scale"):
        if key not in study:
            raise ValueError(f"{path}: study.{key} is missing")
    questions = tuple(Question(str(q["id"]), str(q["text"])) for q in study["questions"])
    scale = tuple(ScalePoint(str(s["value"]), str(s["label"])) for s in study["scale"])
    if len(scale) != 5:
        raise ValueError(f"{path}: study.scale has {len(scale)} points, expected 5")
    pres = study.get("presentation") or {}
    presentation = Presentation(
        main_trials=int(pres.get("main_trials", 8)),
        catch_trials=int(pres.get("catch_trials", 2)),
        seed=int(pres.get("seed", (raw.get("seeds") or {}).get("presentation", 0))),
        randomize_order=bool(pres.get("randomize_order", True)),
        randomize_sides=bool(pres.get("randomize_sides", True)),
    )
    experiments = tuple(
        Experiment(str(e["name"]), str(e.get("method", "aligned")), str(e.get("baseline", "")),
                   tuple(e.get("clips") or ()))
        for e in raw.get("experiments") or ()
    )
    if not experiments:
        raise ValueError(f"{path}: no experiments")
    stimuli: dict[str, Stimulus] = {}
    for i, s in enumerate(raw.get("stimuli") or ()):
        stim = _stimulus(s, f"{path}: stimuli[{i}]")
        if stim.kind not in KINDS:
            raise ValueError(f"{path}: stimuli[{i}].kind {stim.kind!r} not in {KINDS}")
        if stim.method_side not in ("A", "B"):
            raise ValueError(f"{path}: stimuli[{i}].method_side {stim.method_side!r}")
        stimuli[stim.id] = stim
    if raw.get("practice"):
        practice = _stimulus(raw["practice"], f"{path}: practice")
    elif stimuli:  # no practice video built: practise on a main stimulus (its answers are not kept)
        practice = min((s for s in stimuli.values() if s.kind == "main"), key=lambda s: s.id,
                       default=next(iter(stimuli.values())))
    else:
        raise ValueError(f"{path}: no stimuli")
    names = {e.name for e in experiments}
    sides: dict[str, set[str]] = {}
    for stim in stimuli.values():
        if stim.experiment is not None and stim.experiment not in names:
            raise ValueError(f"{path}: stimulus {stim.id} names unknown experiment {stim.experiment!r}")
        sides.setdefault(stim.pair, set()).add(stim.method_side)
    for pair, got in sides.items():
        if got != {"A", "B"}:
            raise ValueError(f"{path}: pair {pair!r} lacks a side order (has {sorted(got)})")
    for stim in [*stimuli.values(), practice]:
        if not (root / stim.file).is_file():
            raise FileNotFoundError(f"{root / stim.file}: video listed in the manifest is missing")
    return Package(
        root=root,
        study_id=str(study["id"]),
        title=str(study.get("title", study["id"])),
        questions=questions,
        scale=scale,
        presentation=presentation,
        platforms=dict(study.get("platforms") or {}),
        experiments=experiments,
        stimuli=stimuli,
        practice=practice,
        exclude_studies=tuple(study.get("exclude_studies") or ()),
    )
