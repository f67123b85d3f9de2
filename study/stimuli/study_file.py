"""Reading the study file (TOML): one parser per table, then the checks across tables.

``docs/study_toml.md`` is the reference of every table and key; ``examples/study.toml`` is a
commented example. Every error is a ``ValueError`` naming the file, the table and the key; unknown
keys, unknown presets and unknown conditions are errors, never silently ignored. Relative paths are
resolved against the study file's folder. Loading clips and checkpoints is the builder's job.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from study.manifest.fields import Table
from study.manifest.model import Presentation
from study.manifest.platform_settings import PlatformSettings
from study.stimuli.config import CatchConfig, InstructedConfig, StudyConfig
from study.stimuli.parse_build import parse_build
from study.stimuli.parse_clips import parse_catch, parse_clips, parse_instructed, parse_practice
from study.stimuli.parse_experiment import parse_experiments
from study.stimuli.parse_platforms import parse_platforms
from study.stimuli.parse_study import (
    parse_audit,
    parse_model,
    parse_presentation,
    parse_questions,
    parse_render,
    parse_scale,
    parse_study_table,
    parse_texts,
)
from study.stimuli.parse_style import parse_style
from study.stimuli.systems import parse_systems, resolve_experiment_systems

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def read_toml(path: Path) -> tuple[str, dict]:
    """The file's text and its parsed TOML (errors name the file)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: study file not found")
    text = path.read_text(encoding="utf-8")
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML ({exc})") from None


def load_study_config(path: str | Path) -> StudyConfig:
    """Parse and validate a study TOML file.

    Raises
    ------
    FileNotFoundError
        if the file is missing.
    ValueError
        for invalid TOML, unknown tables or keys, unknown presets or conditions, or bad values —
        the message names the file, the table and the key.
    """
    path = Path(path).resolve()
    text, data = read_toml(path)
    top = Table(data, "", path)
    study = parse_study_table(top.sub("study", required=True))
    model = parse_model(top.sub("model"))
    style = parse_style(top.sub("style", required=True))
    clips = parse_clips(top.sub("clips", required=True))
    experiments = parse_experiments(top)
    catch = parse_catch(top.sub("catch"))
    instructed = parse_instructed(top.sub("instructed"))
    practice = parse_practice(top.sub("practice"))
    questions = parse_questions(top)
    scale = parse_scale(top.sub("scale"))
    presentation = parse_presentation(top.sub("presentation"), study["seed"], instructed)
    presentation = _check_catches(path, presentation, catch, instructed)
    platforms = parse_platforms(top.sub("platforms"))
    _check_problem_code(path, presentation, platforms)
    render = parse_render(top.sub("render"))
    audit = parse_audit(top.sub("audit"))
    texts = parse_texts(top.sub("texts"))
    systems = parse_systems(top.sub("systems"))
    build = parse_build(top.sub("build"), path.parent)
    experiments, systems = resolve_experiment_systems(experiments, systems, path)
    top.done()
    return StudyConfig(
        **study, source_path=path, source_text=text, model=model, style=style, clips=clips,
        experiments=experiments, catch=catch, instructed=instructed, practice=practice,
        questions=questions, scale=scale, presentation=presentation, platforms=platforms, render=render, audit=audit,
        texts=texts, systems=systems, build=build,
    )


def _check_catches(path: Path, presentation: Presentation, catch: CatchConfig,
                   instructed: InstructedConfig) -> Presentation:
    """``[presentation]`` against ``[catch]`` / ``[instructed]``; ``[catch] end_after_failures``
    moves into the presentation rules."""
    if presentation.catch_trials > catch.count:
        raise ValueError(f"{path}: [presentation] catch_trials: {presentation.catch_trials} per participant "
                         f"but [catch] has only {catch.count} clips")
    if presentation.instructed_trials > (instructed.count if instructed.enabled else 0):
        raise ValueError(f"{path}: [presentation] instructed_trials: more than [instructed] provides")
    if catch.end_after_failures is None:
        return presentation
    checks = presentation.catch_trials + presentation.instructed_trials
    if catch.end_after_failures > checks:
        raise ValueError(f"{path}: [catch] end_after_failures: {catch.end_after_failures} but a participant "
                         f"sees only {checks} catch and instructed trials")
    return dataclasses.replace(presentation, end_after_failures=catch.end_after_failures)


def _check_problem_code(path: Path, presentation: Presentation, platforms: PlatformSettings) -> None:
    """Ending a session on problem reports needs a Prolific code to send the participant back with."""
    prolific = platforms.prolific
    if presentation.end_after_problems is not None and prolific is not None and not prolific.problem_code:
        raise ValueError(f"{path}: [platforms.prolific] problem_code: missing (required by "
                         "[presentation] end_after_problems)")
