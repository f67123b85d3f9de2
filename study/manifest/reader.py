"""Reading the manifest: ``load_manifest`` (the one reader of format 1) and ``manifest_from_dict``.

Loading validates the structure and the cross-references (every stimulus of a pair in both side
orders, experiments that exist, files inside the package) and raises ``ValueError`` naming the file
and the field (``study.manifest.fields``). Unknown keys are ignored, as everywhere in format 1.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from contracts.responses import SCALE_VALUES
from study.manifest.fields import Fields
from study.manifest.model import (
    CLIP_FORMATS,
    CONSENT_KEYS,
    DESIGNS,
    FORMAT_VERSION,
    MANIFEST_NAME,
    SYSTEM_RECORD_KEYS,
    ClipRecord,
    Experiment,
    Manifest,
    Practice,
    Presentation,
    Question,
    ScaleOption,
    Stimulus,
    StudyInfo,
    StudyTexts,
    derangement_problem,
)
from study.manifest.read_checks import check_design_sides, check_pairs, check_presentation_fits
from study.manifest.read_stimuli import read_stimuli


def load_manifest(package_dir: str | Path) -> Manifest:
    """Read and validate ``package_dir/manifest.json`` (or a path to the JSON file itself).

    Raises
    ------
    FileNotFoundError
        if the package folder or its manifest is missing.
    ValueError
        naming the file and the field, for invalid JSON or a field of the wrong type or value.
    """
    path = Path(package_dir)
    if path.is_dir():
        path = path / MANIFEST_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no study manifest here (build one with 'b2f study build')")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    return manifest_from_dict(data, source=str(path))


def manifest_from_dict(data: Any, source: str = MANIFEST_NAME) -> Manifest:
    """Build a validated ``Manifest`` from its JSON dictionary (errors name ``source``)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: manifest: expected an object, got {type(data).__name__}")
    top = Fields(data, "", source)
    fmt = top.get("format", int)
    if fmt != FORMAT_VERSION:
        raise top.error(f"unsupported manifest format {fmt} (this toolkit reads {FORMAT_VERSION})", "format")
    study = _study(top.sub("study", required=True))
    experiments = _experiments(top)
    stimuli = read_stimuli(top, experiments, study)
    check_pairs(top, stimuli)
    practice_raw = top.get("practice", dict, default=None, nullable=True)
    practice = None if practice_raw is None else _practice(top.child(practice_raw, "practice"))
    seeds = top.sub("seeds", required=True)
    for k, v in seeds.data.items():
        if not isinstance(v, int) or isinstance(v, bool):
            raise seeds.error(f"expected int, got {type(v).__name__}", k)
    versions = top.str_map("versions")
    study_file = top.get("study_file", str)
    contact_sheet = top.rel_path("contact_sheet", nullable=True) if top.has("contact_sheet") else None
    built_at = top.get("built_at", str, default=None, nullable=True)
    clips_raw = top.get("clips", dict, default=None, nullable=True)
    clips = None if clips_raw is None else _clips(top.child(clips_raw, "clips"), stimuli)
    character = top.get("character", dict, default=None, nullable=True)
    systems_raw = top.get("systems", dict, default=None, nullable=True)
    systems = None if systems_raw is None else _systems(top.child(systems_raw, "systems"))
    check_presentation_fits(top, study.presentation, experiments, stimuli)
    check_design_sides(top, experiments, stimuli)
    return Manifest(study=study, experiments=experiments, stimuli=stimuli, practice=practice,
                    seeds=dict(seeds.data), versions=versions, study_file=study_file,
                    character=None if character is None else dict(character), systems=systems, format=fmt,
                    contact_sheet=contact_sheet, built_at=built_at, clips=clips)


def _systems(d: Fields) -> dict[str, dict[str, Any]]:
    """``systems``: name -> provenance record (``kind`` required, the other known fields a string
    or null; further keys are kept as they are)."""
    out: dict[str, dict[str, Any]] = {}
    for name in d.data:
        rec = d.child(d.get(name, dict), name)
        record = dict(rec.data)
        record["kind"] = rec.text("kind")
        for key in SYSTEM_RECORD_KEYS[1:]:
            record[key] = rec.get(key, str, default=None, nullable=True)
        out[name] = record
    return out


# --- study ---------------------------------------------------------------------------------------
def _study(d: Fields) -> StudyInfo:
    questions, scale = _questions(d), _scale(d)
    presentation = _presentation(d.sub("presentation", required=True))
    platforms = _platforms(d)
    return StudyInfo(
        id=d.text("id"),
        title=d.text("title"),
        questions=questions,
        scale=scale,
        presentation=presentation,
        platforms=platforms,
        description=d.get("description", str, default=""),
        exclude_studies=d.str_list("exclude_studies"),
        texts=_texts(d.child(d.get("texts", dict, default={}), "texts")),
        pilot=d.get("pilot", bool, default=False),
    )


def _named_items(d: Fields, key: str, what: str, name_key: str) -> Iterator[tuple[Fields, str]]:
    """Each item of the non-empty list ``key`` with its ``name_key`` text, refusing a repeated
    name; items are yielded one at a time, so the caller reads (and refuses) each in turn."""
    raw = d.get(key, list)
    if not raw:
        raise d.error(f"at least one {what} is needed", key)
    seen: set[str] = set()
    for i, item in enumerate(raw):
        child = d.child(item, f"{key}[{i}]")
        name = child.text(name_key)
        if name in seen:
            raise child.error(f"duplicate {what} {name_key} {name!r}", name_key)
        seen.add(name)
        yield child, name


def _questions(d: Fields) -> list[Question]:
    return [Question(id=qid, text=q.text("text")) for q, qid in _named_items(d, "questions", "question", "id")]


def _scale(d: Fields) -> list[ScaleOption]:
    scale = []
    for i, item in enumerate(d.get("scale", list)):
        s = d.child(item, f"scale[{i}]")
        scale.append(ScaleOption(value=s.text("value"), label=s.text("label")))
    if tuple(s.value for s in scale) != SCALE_VALUES:
        raise d.error(f"values must be {list(SCALE_VALUES)} in this order "
                      "(labels are free), got {[s.value for s in scale]}", "scale")
    return scale


def _presentation(p: Fields) -> Presentation:
    positions = p.get("catch_positions", list, default=None, nullable=True)
    for i, v in enumerate(positions or ()):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise p.error(f"expected a 1-based trial position, got {v!r}", f"catch_positions[{i}]")
    presentation = Presentation(
        main_trials=p.integer("main_trials", minimum=1),
        catch_trials=p.integer("catch_trials", minimum=0),
        seed=p.integer("seed"),
        randomize_order=p.get("randomize_order", bool, default=True),
        randomize_sides=p.get("randomize_sides", bool, default=True),
        catch_positions=None if positions is None else list(positions),
        instructed_trials=p.integer("instructed_trials", minimum=0, default=0),
        resume_hours=float(p.get("resume_hours", (int, float), default=24.0)),
        end_after_failures=p.integer("end_after_failures", minimum=1, default=None, nullable=True),
        end_after_problems=p.integer("end_after_problems", minimum=1, default=None, nullable=True),
    )
    if isinstance(p.data.get("resume_hours"), bool) or presentation.resume_hours <= 0:
        raise p.error(f"must be a positive number of hours, got {p.data.get('resume_hours')!r}",
                      "resume_hours")
    if positions is not None:
        catches = presentation.catch_trials + presentation.instructed_trials
        if len(positions) != catches:
            raise p.error(f"{len(positions)} positions for {catches} catch trials", "catch_positions")
        if len(set(positions)) != len(positions) or max(positions, default=0) > presentation.total_trials:
            raise p.error(f"positions must be distinct and <= {presentation.total_trials}, got {positions}",
                          "catch_positions")
    return presentation


def _platforms(d: Fields) -> dict[str, dict[str, Any]]:
    raw = d.child(d.get("platforms", dict, default={}), "platforms")
    platforms: dict[str, dict[str, Any]] = {}
    for name, conf in raw.data.items():
        if name not in ("prolific", "mturk"):
            raise raw.error("unknown platform (expected prolific or mturk)", name)
        platforms[name] = dict(raw.child(conf, name).data)
    return platforms


def _texts(t: Fields) -> StudyTexts:
    """``study.texts``: optional Markdown texts (unknown keys are ignored, as everywhere in format 1)."""
    kw = {k: t.get(k, str, default=None, nullable=True) for k in ("ad", "instructions", "debrief")}
    consent = t.child(t.get("consent", dict, default={}), "consent")
    parts = {}
    for key in CONSENT_KEYS:
        value = consent.get(key, str, default=None, nullable=True)
        if value is not None:
            parts[key] = value
    return StudyTexts(**kw, consent=parts)


# --- experiments, clips, practice ----------------------------------------------------------------
def _experiments(top: Fields) -> list[Experiment]:
    out: list[Experiment] = []
    for e, name in _named_items(top, "experiments", "experiment", "name"):
        clips = e.get("clips", list)
        if not clips or not all(isinstance(c, str) and c for c in clips):
            raise e.error("expected a non-empty list of clip ids", "clips")
        if len(set(clips)) != len(clips):
            raise e.error("duplicate clip ids", "clips")
        der = e.str_map("derangement", default=None, nullable=True)
        problem = None if der is None else derangement_problem(der, clips)
        if problem:
            raise e.error(problem, "derangement")
        design, systems = _design(e)
        out.append(Experiment(name=name, preset=e.get("preset", str, default=None, nullable=True),
                              method=e.text("method"), baseline=e.text("baseline"), clips=list(clips),
                              derangement=der, design=design, systems=systems))
    return out


def _design(e: Fields) -> tuple[str | None, list[str] | None]:
    """An experiment's optional ``design`` and its ``systems`` (distinct, enough for the design)."""
    design = e.get("design", str, default=None, nullable=True)
    if design is None:
        if e.has("systems"):
            raise e.error("systems need a design", "systems")
        return None, None
    if design not in DESIGNS:
        raise e.error(f"expected one of {list(DESIGNS)}, got {design!r}", "design")
    if design == "pairwise":
        return design, e.get("systems", list, default=None, nullable=True)
    systems = e.str_list("systems")
    least = 2 if design == "tournament" else 1
    if len(systems) < least or len(set(systems)) != len(systems):
        raise e.error(f"a {design} needs at least {least} distinct systems, got {systems}", "systems")
    return design, systems


def _clips(raw: Fields, stimuli: list[Stimulus]) -> dict[str, ClipRecord]:
    """``clips``: one record per clip id; every stimulus's clip must have one."""
    out: dict[str, ClipRecord] = {}
    for cid, item in raw.data.items():
        rec = raw.child(item, cid)
        sha = rec.sha256("sha256")
        fmt = rec.text("format")
        if fmt not in CLIP_FORMATS:
            raise rec.error(f"expected one of {list(CLIP_FORMATS)}, got {fmt!r}", "format")
        options = rec.get("import", dict, default=None, nullable=True)
        ood = rec.get("ood", dict, default=None, nullable=True)
        if ood is not None and not isinstance(ood.get("share"), int | float):
            raise rec.error(f"expected a number, got {ood.get('share')!r}", "ood.share")
        out[cid] = ClipRecord(source=rec.text("source"), sha256=sha, format=fmt,
                              import_options=None if options is None else dict(options),
                              ood=None if ood is None else dict(ood))
    missing = sorted({s.clip for s in stimuli} - set(out))
    if missing:
        raise raw.error(f"no record of clip {missing[0]!r} (a stimulus shows it)")
    return out


def _practice(d: Fields) -> Practice:
    sha = d.sha256("sha256")
    return Practice(
        id=d.text("id"),
        file=d.rel_path("file"),
        poster=d.rel_path("poster", nullable=True),
        duration_s=d.number("duration_s"),
        frames=d.integer("frames", minimum=1),
        width=d.integer("width", minimum=2),
        height=d.integer("height", minimum=2),
        sha256=sha,
        fps=d.integer("fps", minimum=1, default=30),
        bytes=d.integer("bytes", minimum=0, default=0),
    )

