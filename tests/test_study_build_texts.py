"""The participant texts travel TOML ``[texts]`` -> build config -> manifest ``study.texts`` ->
server (filled and rendered as safe Markdown); defaults count the real trials and questions."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
from test_study_build_config import BASE, write
from test_study_build_manifest import sample

from study.manifest.model import StudyTexts
from study.manifest.reader import manifest_from_dict
from study.server.served_study import Package, min_viewport
from study.server.texts import estimate_minutes, render_markdown, texts_for
from study.stimuli.study_file import load_study_config

TEXTS = """
[texts]
ad = "Compare **two** characters: {trials} videos, {questions}, about {minutes} min, {pay}."
instructions = { file = "instructions.md" }

[texts.consent]
researcher = "Dr Ada Example"
institution = "University of Somewhere"
contact = "ada@example.org"
approval = "ETH-2026-042"
pay = "GBP 2.00"
risks = "None known. <script>alert(1)</script>"
"""


def test_texts_table_with_a_file_reaches_the_manifest(tmp_path):
    (tmp_path / "instructions.md").write_text("Watch each of the {trials} videos.\n", encoding="utf-8")
    cfg = load_study_config(write(tmp_path, BASE + TEXTS))
    assert cfg.texts.instructions == "Watch each of the {trials} videos.\n"  # the file's text, embedded
    assert cfg.texts.consent["approval"] == "ETH-2026-042" and cfg.texts.debrief is None
    data = sample()
    data["study"]["texts"] = cfg.texts.to_dict()
    manifest = manifest_from_dict(data)
    assert manifest.study.texts == cfg.texts
    assert manifest.to_dict()["study"]["texts"] == cfg.texts.to_dict()  # round trip


def test_manifests_without_texts_stay_as_they_were():
    manifest = manifest_from_dict(sample())
    assert manifest.study.texts == StudyTexts()
    assert "texts" not in manifest.to_dict()["study"]  # nothing new written for older readers
    future = copy.deepcopy(sample())
    future["study"]["texts"] = {"ad": "x", "survey": "a later key", "consent": {"pay": "1", "new": "y"}}
    assert manifest_from_dict(future).study.texts == StudyTexts(ad="x", consent={"pay": "1"})


@pytest.mark.parametrize("extra, message", [
    ('[texts]\nad = "Hi {name}"\n', r"\[texts\] ad: unknown placeholder \{name\}"),
    ('[texts]\nadvert = "x"\n', r"\[texts\].*unknown key 'advert'"),
    ('[texts.consent]\nethics = "x"\n', r"\[texts.consent\].*unknown key 'ethics'"),
    ('[texts]\ndebrief = { file = "missing.md" }\n', r"\[texts.debrief\] file: text file .* not found"),
    ('[texts]\nad = "  "\n', r"\[texts\] ad: must not be empty"),
])
def test_bad_texts_name_the_key(tmp_path, extra, message):
    with pytest.raises(ValueError, match=message):
        load_study_config(write(tmp_path, BASE + extra))


def _package(texts: StudyTexts) -> Package:
    m = manifest_from_dict(sample())
    stimuli = {s.id: s for s in m.stimuli}
    return Package(root=Path("/nonexistent"), study_id="s", title="T", questions=tuple(m.study.questions),
                   scale=tuple(m.study.scale), presentation=m.study.presentation,
                   platforms={"mturk": {"reward": "1.50"}}, experiments=tuple(m.experiments),
                   stimuli=stimuli, practice=m.practice, texts=texts)


def test_defaults_fill_in_the_real_counts_and_duration():
    pkg = _package(StudyTexts())
    texts = texts_for(pkg, min_viewport(pkg))
    # by hand: 3 trials x (2 s video + 4 s + 5 s x 1 question) + 2 s practice + 5 s + 150 s = 190 s
    assert estimate_minutes(pkg) == 4 and texts.minutes == 4
    for html in (texts.ad, texts.consent):
        assert "3 short videos" in html and "1 question" in html and "3 questions" not in html
    assert texts.pay == "$1.50" and "$1.50" in texts.consent and "about 4 minutes" in texts.consent
    assert "face inset" in texts.instructions and "questions unlock when the video has ended" in texts.instructions


def test_study_texts_are_rendered_safely():
    pkg = _package(StudyTexts(ad="**Hi** [site](https://example.org) [x](javascript:alert(1)) {trials}",
                              consent={"researcher": "Dr A", "risks": "<script>alert(1)</script>",
                                       "pay": "GBP 2.00"}))
    texts = texts_for(pkg, min_viewport(pkg))
    assert "<strong>Hi</strong>" in texts.ad and " 3</p>" in texts.ad
    assert 'href="https://example.org" target="_blank" rel="noopener noreferrer"' in texts.ad
    assert 'href="javascript' not in texts.ad  # refused by markdown-it's link check
    assert "<script>" not in texts.consent and "&lt;script&gt;alert(1)&lt;/script&gt;" in texts.consent
    assert "Dr A" in texts.consent and "GBP 2.00" in texts.consent and texts.pay == "GBP 2.00"
    assert str(render_markdown("<b>x</b>")) == "<p>&lt;b&gt;x&lt;/b&gt;</p>\n"
