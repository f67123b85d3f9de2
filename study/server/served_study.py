"""The served study: a study package as the server sees it (the manifest plus the serving rules).

The manifest itself is read and validated by :func:`study.manifest.reader.load_manifest` (the one
reader of format 1, shared with the builder and ``b2f study check``); this module adds what serving
needs: stimuli by id, a practice video (a main stimulus when the package has none), file names
restricted to ``videos/`` and ``posters/``, and every listed file present. Only the standard
library and ``study.manifest`` are imported, so the web side never pulls in torch or pyrender.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from contracts.responses import KINDS
from study.manifest.model import (
    Experiment,
    Practice,
    Presentation,
    Question,
    ScaleOption,
    Stimulus,
    StudyTexts,
)
from study.manifest.reader import load_manifest

__all__ = ["KINDS", "Experiment", "Package", "Practice", "Presentation", "Question", "ScaleOption",
           "Stimulus", "StudyTexts", "load_package", "min_viewport"]

#: the trial page's layout (static/study.css), measured in Chromium at the minimum viewport
#: (tests/test_server_browser_participant.py checks the page then fits with < 4 px to spare):
#: ``main``'s padding either side of the video; and, below and above the video, the fixed
#: heights of the page padding, the title, the controls row and the Next row
#: (``TRIAL_CHROME_PX``) plus one fieldset and its margin per question (``QUESTION_PX``)
VIEWPORT_MARGIN_W_PX = 32
MIN_PAGE_W_PX = 810  # the five default answer labels of a question on one line (measured: 809.1)
TRIAL_CHROME_PX = 137.6
QUESTION_PX = 57.6
_SAFE_FILE = re.compile(r"^(videos|posters)/[A-Za-z0-9_.-]+\.(mp4|png|jpg|webm)$")


@dataclass(frozen=True)
class Package:
    """A study package as the server sees it."""

    root: Path
    study_id: str
    title: str
    questions: tuple[Question, ...]
    scale: tuple[ScaleOption, ...]
    presentation: Presentation
    platforms: dict[str, Any]
    experiments: tuple[Experiment, ...]
    stimuli: dict[str, Stimulus]
    practice: Stimulus | Practice
    exclude_studies: tuple[str, ...] = ()
    texts: StudyTexts = StudyTexts()
    pilot: bool = False  # built as a pilot (study.manifest.model.StudyInfo.pilot)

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


def min_viewport(package: Package) -> tuple[int, int]:
    """The smallest browser viewport ``(width, height)`` in CSS pixels that shows the widest video
    at its rendered size with every question and the Next button below it, without scrolling.
    A larger window shows the video larger (``static/study.js`` ``fitVideo``, up to
    ``VIDEO_MAX_SCALE``)."""
    width = max(package.max_width() + VIEWPORT_MARGIN_W_PX, MIN_PAGE_W_PX)
    height = package.max_height() + TRIAL_CHROME_PX + QUESTION_PX * len(package.questions)
    return width, math.ceil(round(height, 3))


def load_package(package_dir: str | Path) -> Package:
    """Read ``package_dir/manifest.json`` and check it can be served.

    Raises
    ------
    FileNotFoundError : the folder, the manifest or a listed video or poster is missing.
    ValueError : the manifest is malformed (the message names the field) or lists a file outside
        ``videos/`` and ``posters/``.
    """
    root = Path(package_dir).resolve()
    path = root / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no manifest.json (is {root} a built study package?)")
    manifest = load_manifest(root)
    stimuli = {s.id: s for s in manifest.stimuli}
    if not stimuli:
        raise ValueError(f"{path}: no stimuli")
    # no practice video built: practise on a main stimulus (its answers are not kept)
    practice = manifest.practice or min((s for s in stimuli.values() if s.kind == "main"),
                                        key=lambda s: s.id, default=next(iter(stimuli.values())))
    for item in [*stimuli.values(), practice]:
        for file in (item.file, item.poster):
            if file is None:
                continue
            if not _SAFE_FILE.match(file):
                raise ValueError(f"{path}: stimulus {item.id}: file {file!r} is not videos/<name>.mp4 or posters/<name>.png")
            if not (root / file).is_file():
                raise FileNotFoundError(f"{root / file}: file listed in the manifest is missing")
    study = manifest.study
    return Package(
        root=root,
        study_id=study.id,
        title=study.title,
        questions=tuple(study.questions),
        scale=tuple(study.scale),
        presentation=study.presentation,
        platforms=dict(study.platforms),
        experiments=tuple(manifest.experiments),
        stimuli=stimuli,
        practice=practice,
        exclude_studies=tuple(study.exclude_studies),
        texts=study.texts,
        pilot=study.pilot,
    )
