"""Pure parts of the HIT server, without Flask: lifecycle, least-filled assignment, the seeded plan,
the package reader, and the import boundary (no torch / pyrender on the web side)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from datetime import datetime, timedelta, timezone

import pytest

from study.manifest.plan import make_plan, participant_seed
from study.server.assignment import counts_toward_fill, slot_experiment
from study.server.lifecycle import Status, advance, is_finished
from study.server.served_study import Package, load_package

NOW = datetime(2026, 1, 1, 12, tzinfo=timezone.utc)
HOUR = timedelta(hours=1)

pytest_plugins = ("server_fixtures",)  # fixtures: package_dir, db_url, app, client


def plan_for(pkg: Package, experiment: str, seed: int) -> list:
    """The plan the server draws for a participant of ``experiment`` (study.server.enrol)."""
    return make_plan(pkg.presentation, pkg.experiment(experiment), pkg.stimuli.values(), seed)


def test_lifecycle_is_ordered_and_forward_only():
    assert Status.ALLOCATED < Status.STARTED < Status.COMPLETED < Status.SUBMITTED < Status.CREDITED
    assert advance(Status.ALLOCATED, Status.CHECKED) == Status.CHECKED
    assert advance(Status.CHECKED, Status.DECLINED) == Status.DECLINED
    with pytest.raises(ValueError, match="cannot go back"):
        advance(Status.COMPLETED, Status.STARTED)
    with pytest.raises(ValueError, match="already ended"):
        advance(Status.DECLINED, Status.CONSENTED)
    with pytest.raises(ValueError, match="after the trials started"):
        advance(Status.STARTED, Status.DECLINED)
    assert is_finished(Status.SUBMITTED) and not is_finished(Status.STARTED)


def test_only_finished_and_recent_participants_fill_a_slot():
    assert counts_toward_fill(Status.COMPLETED, NOW - 10 * HOUR, NOW, HOUR)  # finished long ago
    assert not counts_toward_fill(Status.STARTED, NOW - 2 * HOUR, NOW, HOUR)  # abandoned
    assert counts_toward_fill(Status.STARTED, NOW - timedelta(minutes=5), NOW, HOUR)  # in progress
    assert not counts_toward_fill(Status.DECLINED, NOW, NOW, HOUR)
    assert counts_toward_fill(Status.ALLOCATED, NOW - HOUR, NOW, HOUR)  # exactly at the timeout
    assert not counts_toward_fill(Status.REFUSED, NOW, NOW, HOUR)


def test_an_unchecked_allocation_holds_its_slot_only_for_the_check_timeout():
    quarter = timedelta(minutes=15)
    assert counts_toward_fill(Status.ALLOCATED, NOW - timedelta(minutes=10), NOW, HOUR, quarter)
    assert not counts_toward_fill(Status.ALLOCATED, NOW - timedelta(minutes=20), NOW, HOUR, quarter)
    assert counts_toward_fill(Status.CHECKED, NOW - timedelta(minutes=20), NOW, HOUR, quarter)  # past the check


def test_slots_go_round_robin_in_manifest_order():
    assert [slot_experiment(seq, ["static", "misaligned"]) for seq in range(5)] == [
        "static", "misaligned", "static", "misaligned", "static"]
    assert slot_experiment(4, ["b", "a", "c"]) == "a"
    with pytest.raises(ValueError):
        slot_experiment(0, [])


def test_plan_is_reproducible_from_the_seed(package_dir):
    pkg = load_package(package_dir)
    a = plan_for(pkg, "static", 42)
    assert a == plan_for(pkg, "static", 42)
    assert a != plan_for(pkg, "static", 43)
    seed = participant_seed(1234, "abc")
    assert seed == participant_seed(1234, "abc") and seed != participant_seed(1234, "abd")


def test_plan_content(package_dir):
    pkg = load_package(package_dir)
    for seed in range(30):
        plan = plan_for(pkg, "misaligned", seed)
        assert [t.position for t in plan] == list(range(1, 11))  # 8 main + 2 catch (presentation)
        mains = [t for t in plan if t.kind == "main"]
        catches = [t for t in plan if t.kind != "main"]
        assert len(mains) == 8 and len(catches) == 2 and plan[0].kind == "main"
        assert len({t.pair for t in plan}) == 10  # no pair twice
        assert all(pkg.stimuli[t.stimulus].experiment == "misaligned" for t in mains)
        assert all(pkg.stimuli[t.stimulus].experiment is None for t in catches)
        assert Counter(t.method_side for t in mains) == {"A": 4, "B": 4}  # balanced sides
        for t in plan:  # the chosen stimulus really shows the method on the drawn side
            assert pkg.stimuli[t.stimulus].method_side == t.method_side
            assert pkg.stimuli[t.stimulus].pair == t.pair


def test_plan_refuses_an_impossible_presentation(package_dir, tmp_path):
    import shutil

    shutil.copytree(package_dir, tmp_path / "p", ignore=shutil.ignore_patterns("instance"))
    m = json.loads((tmp_path / "p" / "manifest.json").read_text())
    m["study"]["presentation"]["main_trials"] = 9
    (tmp_path / "p" / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="has 8 main pairs but a participant sees 9"):
        plan_for(load_package(tmp_path / "p"), "static", 0)


def test_package_reader_errors(package_dir, tmp_path):
    import shutil

    with pytest.raises(FileNotFoundError, match="no manifest.json"):
        load_package(tmp_path)
    shutil.copytree(package_dir, tmp_path / "p", ignore=shutil.ignore_patterns("instance"))
    path = tmp_path / "p" / "manifest.json"
    good = json.loads(path.read_text())
    bad = json.loads(path.read_text())
    bad["stimuli"] = [s for s in bad["stimuli"] if not (s["pair"] == "static:clip_0" and s["method_side"] == "B")]
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="static:clip_0"):
        load_package(tmp_path / "p")
    bad = dict(good, format=2)
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="unsupported manifest format 2"):
        load_package(tmp_path / "p")
    escape = json.loads(json.dumps(good))
    escape["stimuli"][0]["file"] = "../etc/passwd"
    path.write_text(json.dumps(escape))
    with pytest.raises(ValueError, match="must be a relative path inside the package"):
        load_package(tmp_path / "p")
    elsewhere = json.loads(json.dumps(good))  # inside the package, but not a served folder
    elsewhere["stimuli"][0]["file"] = "instance/study.sqlite3"
    path.write_text(json.dumps(elsewhere))
    with pytest.raises(ValueError, match="is not videos/"):
        load_package(tmp_path / "p")


def test_web_side_never_imports_torch_or_pyrender(package_dir, tmp_path):
    code = (
        "import sys\n"
        "from study.server import create_app\n"
        "import study.server.export, study.platforms.mturk, study.platforms.prolific, study.simulate.http_participant, study.server.cli\n"
        f"app = create_app({{'PACKAGE_DIR': {str(package_dir)!r}, 'INSTANCE_PATH': {str(tmp_path)!r}}})\n"
        "app.test_client().get('/?local=x')\n"
        "bad = [m for m in ('torch', 'pyrender', 'OpenGL', 'trimesh') if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", out.stdout


def test_commands_refuse_bad_input(tmp_path):
    from study.server.cli import export_main, serve_main
    from study.server.cli import init_db_main as initdb_main

    with pytest.raises(FileNotFoundError, match="not a study package"):
        serve_main([str(tmp_path)])
    with pytest.raises(FileNotFoundError, match="no study database"):
        export_main([str(tmp_path), "--out", str(tmp_path / "r.csv")])
    with pytest.raises(SystemExit):
        export_main(["--out", str(tmp_path / "r.csv")])
    db = f"sqlite:///{tmp_path / 'x.sqlite3'}"
    assert initdb_main(["--db", db]) == 0 and initdb_main(["--db", db]) == 0  # idempotent
    assert export_main(["--db", db, "--out", str(tmp_path / "r.csv")]) == 0
    assert (tmp_path / "r.csv").read_text().startswith("study,experiment,participant,platform,worker_hash,")


def test_tournament_participants_see_each_comparison_equally_often(package_dir):
    # a tournament of 4 systems (6 comparisons) on 5 clips: every participant's 10 main trials hold
    # each comparison once or twice (a balanced subset), each on a different clip
    import dataclasses
    import itertools

    pkg = load_package(package_dir)
    template = next(s for s in pkg.stimuli.values() if s.kind == "main")
    systems = ["b2f", "v2", "ridge", "static"]
    stimuli = {sid: s for sid, s in pkg.stimuli.items() if s.kind != "main"}
    for clip, (a, b) in itertools.product([f"c{i}" for i in range(5)], itertools.combinations(systems, 2)):
        pair = f"t:{clip}:{a}~{b}"
        for side in ("A", "B"):
            sid = f"{pair}:{side}"
            stimuli[sid] = dataclasses.replace(template, id=sid, pair=pair, experiment="t", clip=clip,
                                               side_a=a if side == "A" else b, side_b=b if side == "A" else a,
                                               method_side=side, baseline=b)
    exp = dataclasses.replace(pkg.experiments[0], name="t", design="tournament", systems=systems)
    pkg = dataclasses.replace(pkg, experiments=(exp,), stimuli=stimuli)
    n_main = pkg.presentation.main_trials
    for seed in range(20):
        mains = [t for t in plan_for(pkg, "t", seed) if t.kind == "main"]
        assert len(mains) == n_main == len({t.pair for t in mains})
        per = Counter(tuple(sorted(t.pair.rsplit(":", 1)[1].split("~"))) for t in mains)
        assert len(per) == 6 and max(per.values()) - min(per.values()) <= 1, per
        assert plan_for(pkg, "t", seed) == plan_for(pkg, "t", seed)
