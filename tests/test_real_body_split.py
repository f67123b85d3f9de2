"""The held-out split of the real-body world (whole takes, whole content x style cells) and of
``b2f train --holdout`` (a captured take goes to one side with every augmented copy of it)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from b2f.model.checkpoint import load_checkpoint
from b2f.synth.bodies import held_out_takes, parse_cells
from b2f.training.split import clip_groups, split_groups
from toolkit.cli import main as b2f_main

DATA = Path(__file__).parent / "data" / "bandai"
#: the three captured fixture bodies, filed under Motiondataset-2 names in three cells
LAYOUT = {
    "dataset-2_walk_normal_001": "dataset-1_walk_normal_002", "dataset-2_walk_normal_002": "dataset-1_run_masculinity_001",
    "dataset-2_walk_normal_003": "dataset-1_byebye_angry_001", "dataset-2_walk_active_001": "dataset-1_walk_normal_002",
    "dataset-2_walk_active_002": "dataset-1_run_masculinity_001", "dataset-2_run_normal_001": "dataset-1_byebye_angry_001",
}  # fmt: skip


def test_takes_are_drawn_per_cell_and_cells_parse():
    stems = [f"dataset-2_walk_normal_{i:03d}" for i in range(1, 41)] + [f"dataset-2_run_active_{i:03d}" for i in range(1, 21)]
    held = held_out_takes(stems, 0.1, seed=3)
    assert sum("walk_normal" in s for s in held) == 4 and sum("run_active" in s for s in held) == 2
    # a take's fate does not depend on the other cells or on the order of the files
    assert held_out_takes(stems[:40][::-1], 0.1, seed=3) == {s for s in held if "walk_normal" in s}
    assert held_out_takes(stems, 0.1, seed=4) != held and held_out_takes(stems, 0.0, seed=3) == set()
    assert held_out_takes(["dataset-2_run_normal_001"], 0.1, seed=3) == set()  # a lone take stays in training
    assert parse_cells("walk:elderly, run:active,") == (("walk", "elderly"), ("run", "active"))
    with pytest.raises(ValueError, match="'walk' is not CONTENT:STYLE"):
        parse_cells("walk")
    with pytest.raises(ValueError, match="must be in"):
        held_out_takes(stems, 1.0, seed=0)


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("bodies2")
    for stem, fixture in LAYOUT.items():
        shutil.copy(DATA / f"{fixture}.bvh", src / f"{stem}.bvh")
    out = tmp_path_factory.mktemp("cells") / "w"
    rc = b2f_main(["synth", "--bodies", str(src), "--out", str(out), "--holdout-cells", "run:normal",
                   "--holdout-takes", "0.34", "--augment", "mirror", "--seed", "5", "--no-progress"])
    assert rc == 0
    return out


def _metas(part: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in (part / "meta" / "captured").glob("*.json")}


def test_world_holds_out_whole_cells_and_takes(world):
    train, held = _metas(world / "train"), _metas(world / "heldout")
    assert {m["holdout"] for m in held.values()} == {"cell", "take"} and all(m["holdout"] is None for m in train.values())
    assert held["dataset-2_run_normal_001"]["holdout"] == "cell"
    # one take of each trained cell is held out (0.34 of 3 and of 2), never augmented
    assert sorted(m["content"] + ":" + m["style"] for m in held.values() if m["holdout"] == "take") == [
        "walk:active", "walk:normal"]
    assert all(m["augment"] is None for m in held.values())
    sources = {Path(m["source"]).stem for m in train.values()}
    assert sources.isdisjoint(Path(m["source"]).stem for m in held.values())
    assert len(train) == 2 * len(sources) == 6  # every training take with its mirrored copy
    w = json.loads((world / "heldout" / "world.json").read_text())
    assert w["holdout_cells"] == ["run:normal"] and w["holdout_takes"] == 0.34


def test_train_holdout_keeps_every_copy_with_its_source(world, tmp_path):
    """Issue 39, point 1: ``--holdout`` on an augmented world holds out sources, not copies."""
    from b2f.synth import generate_world

    # the fixture takes are shorter than a training crop: a small procedural world gives the segments
    generate_world(tmp_path / "proc", n_clips=3, seed=2, duration_s=4.0, progress=False)
    run = tmp_path / "run"
    rc = b2f_main(["train", "--data", str(tmp_path / "proc"), "--data", str(world / "train"), "--out", str(run),
                   "--preset", "tiny", "--holdout", "0.34", "--steps", "1", "--batch-size", "2", "--threads", "1",
                   "--seed", "1"])
    assert rc == 0
    extra = load_checkpoint(run / "final.pt")["extra"]
    metas = _metas(world / "train")
    extra["train_clips"] = [n for n in extra["train_clips"] if n in metas]
    extra["heldout_clips"] = [n for n in extra["heldout_clips"] if n in metas]

    def src(name: str) -> str:
        return Path(metas[name]["source"]).stem

    train_src = {src(n) for n in extra["train_clips"]}
    held_src = {src(n) for n in extra["heldout_clips"]}
    assert held_src and train_src and train_src.isdisjoint(held_src)
    assert len(extra["heldout_clips"]) == 2  # one source, its take and its mirrored copy
    groups = extra["clip_groups"]
    assert groups["by"] == "source" and len(groups["keys"]) == 3 + 3  # three procedural clips, three sources
    held_keys = {groups["keys"][g] for g in groups["heldout"]}
    assert {f"source:{s}" for s in held_src} <= held_keys


def test_per_clip_split_would_leak_and_grouping_fixes_it(world):
    """The old per-clip split puts a copy on one side and its source on the other; the grouped one cannot."""
    part = world / "train"
    paths = sorted((part / "motion_data" / "smplx_322" / "captured").glob("*.npy"))
    names = [p.stem for p in paths]
    by_source = clip_groups(names, paths, "source")
    leaks = 0
    for seed in range(20):
        for by in ("clip", "source"):
            tr, ho = split_groups(clip_groups(names, paths, by), 0.5, seed)
            crossed = {by_source[i] for i in tr} & {by_source[i] for i in ho}
            if by == "source":
                assert not crossed
            else:
                leaks += bool(crossed)
    assert leaks > 10
    assert clip_groups(names, paths, "cell")[0].startswith("cell:walk:")
    with pytest.raises(ValueError, match="actor"):
        clip_groups(names, paths, "actor")
