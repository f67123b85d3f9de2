"""Study TOML parsing and validation (study.stimuli.config): defaults, errors naming the key, clip roles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from study.stimuli.clip_plan import plan_clips
from study.stimuli.config import DEFAULT_QUESTIONS, DEFAULT_SCALE_LABELS
from study.stimuli.study_file import load_study_config

REPO = Path(__file__).resolve().parents[1]

BASE = """
[study]
id = "t"
title = "Test study"

[clips]
paths = ["c0.npy", "c1.npy", "c2.npy", "c3.npy", "c4.npy", "c5.npy"]
main = 3
duration_s = 1.0

[style]
clip = "c5.npy"

[[experiments]]
preset = "static"

[[experiments]]
preset = "misaligned"

[catch]
clips = 2

[presentation]
main_trials = 3
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_are_the_papers_questions_and_scale(tmp_path):
    cfg = load_study_config(write(tmp_path, BASE))
    # the paper, "Perceptual Study": three questions, five-point scale "Strongly A" .. "Strongly B"
    assert [q.id for q in cfg.questions] == ["naturalness", "engagement", "expressiveness"]
    assert cfg.questions == DEFAULT_QUESTIONS
    assert "natural & realistic" in cfg.questions[0].text
    assert [s.label for s in cfg.scale] == list(DEFAULT_SCALE_LABELS)
    assert cfg.scale[2].label == "No difference"
    # the paper: 10 trials each, 2 of them catch trials; catch pose changes once per second
    assert cfg.presentation.catch_trials == 2 and cfg.catch.hold_frames == 30
    assert [(e.name, e.method, e.baseline) for e in cfg.experiments] == [
        ("static", "aligned", "static"), ("misaligned", "aligned", "misaligned")]
    assert cfg.model.checkpoint is None and cfg.model.converter is None  # embedded defaults
    assert cfg.style.path == tmp_path / "c5.npy"  # relative to the study file


def test_example_study_file_parses():
    cfg = load_study_config(REPO / "examples" / "study.toml")
    assert cfg.clips.synthetic_clips == 12 and cfg.clips.main == 8
    assert cfg.presentation.main_trials == 8 and cfg.presentation.catch_trials == 2
    assert set(cfg.platforms.to_manifest()) == {"prolific", "mturk"}
    assert cfg.platforms.mturk.qualifications.to_manifest() == {
        "approval_rate": 95, "number_approved": 500, "locale": ["US", "GB", "CA"]}
    assert cfg.platforms.mturk.assignments == 30 and cfg.platforms.mturk.reward == "1.50"


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('preset = "misaligned"', 'preset = "misalinged"', "unknown experiment preset 'misalinged'"),
        ("main = 3", "main = 3\nmian = 4", "[clips]: unknown key 'mian'"),
        ('title = "Test study"', 'title = "Test study"\ncolour = 1', "[study]: unknown key 'colour'"),
        ('preset = "static"', 'method = "aligned"\nbaseline = "frozen"', "unknown condition 'frozen'"),
        ('preset = "static"', 'preset = "static"\nbaseline = "step"', "a preset fixes the conditions"),
        ("duration_s = 1.0", 'duration_s = "long"', "duration_s"),
        ('clip = "c5.npy"', 'clip = "c5.npy"\nembedding = "e.npz"', "exactly one of"),
        ("main_trials = 3", "main_trials = 3\ncatch_positions = [1]", "catch_positions"),
        ("[catch]\nclips = 2", "[catch]\nclips = 1", "catch_trials: 2 per participant"),
        ('title = "Test study"', 'title = 5', "[study] title: expected str"),
    ],
)
def test_bad_study_files_name_the_key(tmp_path, old, new, message):
    assert old in BASE
    with pytest.raises(ValueError) as err:
        load_study_config(write(tmp_path, BASE.replace(old, new, 1)))
    assert message in str(err.value)
    assert str(tmp_path / "study.toml") in str(err.value)


def test_unknown_top_level_table_and_platform_keys(tmp_path):
    with pytest.raises(ValueError, match="top level: unknown key 'renderer'"):
        load_study_config(write(tmp_path, BASE + "\n[renderer]\nwidth = 2\n"))
    with pytest.raises(ValueError, match=r"\[platforms.mturk\] reward"):
        load_study_config(write(tmp_path, BASE + '\n[platforms.mturk]\nreward = "1.5"\n'))
    with pytest.raises(ValueError, match=r"\[platforms\]: unknown key 'upwork'"):
        load_study_config(write(tmp_path, BASE + '\n[platforms.upwork]\nx = 1\n'))


def test_invalid_toml_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="invalid TOML"):
        load_study_config(write(tmp_path, "[study\n"))
    with pytest.raises(FileNotFoundError, match="study file not found"):
        load_study_config(tmp_path / "nope.toml")


def test_custom_experiment_style_override_and_interpolation(tmp_path):
    text = BASE + """
[[experiments]]
name = "steps"
method = "static"
baseline = "step"
clips = ["c0", "c1", "c2"]
[experiments.style.interpolate]
ratio = 0.25
a = { clip = "c5.npy", frames = [0, 10] }
b = { embedding = "e.npz" }
"""
    cfg = load_study_config(write(tmp_path, text))
    exp = cfg.experiments[2]
    assert (exp.name, exp.method, exp.baseline, exp.clips) == ("steps", "static", "step", ("c0", "c1", "c2"))
    assert exp.style.kind == "interpolate" and exp.style.ratio == 0.25
    assert exp.style.a.frames == (0, 10) and exp.style.b.path == tmp_path / "e.npz"
    with pytest.raises(ValueError, match="ratio: must be in"):
        load_study_config(write(tmp_path, text.replace("ratio = 0.25", "ratio = 1.5")))


def test_clip_roles_main_then_catch_then_practice(tmp_path):
    cfg = load_study_config(write(tmp_path, BASE))
    plan = plan_clips(cfg)
    assert [c.id for c in plan.main] == ["c0", "c1", "c2"]
    assert [c.id for c in plan.catch] == ["c3", "c4"]  # clips of their own
    assert plan.practice.id == "c5"


def test_clip_plan_errors(tmp_path):
    too_many = BASE.replace("main = 3", "main = 5")
    with pytest.raises(ValueError, match="the pool has 6 clips, too few"):
        plan_clips(load_study_config(write(tmp_path, too_many)))
    cfg = load_study_config(write(tmp_path, BASE.replace("main_trials = 3", "main_trials = 4")))
    with pytest.raises(ValueError, match="3 clips but \\[presentation\\] main_trials = 4"):
        plan_clips(cfg)
    with pytest.raises(FileNotFoundError, match="clip folder not found"):
        plan_clips(load_study_config(write(tmp_path, BASE.replace(
            'paths = ["c0.npy", "c1.npy", "c2.npy", "c3.npy", "c4.npy", "c5.npy"]', 'directory = "nowhere"'))))


def test_directory_pool_sorted_with_random_selection_seeded(tmp_path):
    d = tmp_path / "clips" / "sub"
    d.mkdir(parents=True)
    for i in range(6):
        np.save(d / f"k{i}.npy", np.zeros((40, 322), np.float32))
    text = BASE.replace('paths = ["c0.npy", "c1.npy", "c2.npy", "c3.npy", "c4.npy", "c5.npy"]',
                        'directory = "clips"')
    plan = plan_clips(load_study_config(write(tmp_path, text)))
    assert [c.id for c in plan.pool] == [f"k{i}" for i in range(6)]
    text_r = text.replace('directory = "clips"', 'directory = "clips"\nselect = "random"')
    a = plan_clips(load_study_config(write(tmp_path, text_r)))
    b = plan_clips(load_study_config(write(tmp_path, text_r)))
    assert a == b and sorted(c.id for c in a.pool) == [f"k{i}" for i in range(6)]
