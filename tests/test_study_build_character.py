"""A study with a character: ``[render] character = "c.glb"`` builds a package whose manifest
records the character, and an edited character file re-renders every stimulus."""

from __future__ import annotations

import pytest
from test_study_build_e2e import study_toml, world  # noqa: F401  (the module's world fixture)

from render.character.synthetic import HumanoidSpec, write_humanoid
from study.manifest.check import check_package
from study.manifest.reader import load_manifest
from study.stimuli.builder import build_study


@pytest.mark.slow
@pytest.mark.requires_gl
@pytest.mark.requires_ffmpeg
def test_study_with_a_character_records_it_and_rerenders_when_it_changes(world, tmp_path, gl_ok):  # noqa: F811
    char = write_humanoid(tmp_path / "c.glb", HumanoidSpec(detail=0.4))
    toml = tmp_path / "study.toml"
    toml.write_text(study_toml(world) + 'character = "c.glb"\n')
    first = build_study(toml, tmp_path / "pkg", workers=2, progress=False)
    m = load_manifest(first.out_dir)
    assert m.character is not None and m.character["file"] == "c.glb"
    assert m.character["arkit_found"] == 52 and m.character["joints_mapped"] == 22
    report = check_package(first.out_dir)
    assert not [p for p in report.problems if "character" in p], report.problems
    again = build_study(toml, tmp_path / "pkg", workers=2, progress=False)
    assert again.rendered == 0
    write_humanoid(char, HumanoidSpec(detail=0.4, a_pose=True))  # an edited character file
    third = build_study(toml, tmp_path / "pkg", workers=2, progress=False)
    assert third.rendered == first.rendered and third.reused == 0
    assert load_manifest(third.out_dir).character["sha256"] != m.character["sha256"]
    bad = tmp_path / "bad.toml"
    (tmp_path / "x.glb").write_text("not a model")
    bad.write_text(study_toml(world) + 'character = "x.glb"\n')
    with pytest.raises(ValueError, match="x.glb.*not a glTF"):
        build_study(bad, tmp_path / "pkg2", workers=1, progress=False)
