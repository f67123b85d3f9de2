"""Time the power search of ``b2f study predict`` before and after issue 39 (point 6), on the same
four-system tournament, in one run.

* **before**: every N of the bisection simulates ``--sims`` fresh studies and analyses each end
  to end with 200 resamples (``toolkit.predict_power.simulated_power``, the pre-issue search);
* **after**: ``toolkit.predict_systems.predict_systems`` at its defaults (simulate once at the
  largest N and subsample; ``search_resamples`` per study), and the whole ``b2f study predict``
  command (``toolkit.predict.main``, imports excluded);
* **agreement**: at a few N, the separation shares of the search's resamples against the
  report's own 2,000 (same simulated studies; the report's test is what the search predicts).

Without ``--package`` it builds the issue-29 test package (5 clips of a procedural world, 2 main
clips of 1 s, systems b2f, a perturbed second checkpoint, the ridge anchor and static; rendering
takes a minute or two). Pause other CPU work first; the load average is recorded.

    PYOPENGL_PLATFORM=osmesa .venv/bin/python bench/predict_power.py --json out.json [--package PKG]

CPU seconds (this process) are printed beside the wall times: on a shared machine they are the
nearer figure for an idle one (the search runs on one core).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

STUDY = """
[study]
id = "systems"
title = "Four systems"
seed = 2

[clips]
paths = [{paths}]
main = 2
duration_s = 1.0

[style]
clip = "{style}"

[systems.b2f]
checkpoint = "default"
[systems.b2f_v2]
checkpoint = "v2.pt"
[systems.anchor]
kind = "ridge"
world = "{world}"
[systems.static]
kind = "static"

[[experiments]]
design = "tournament"
systems = ["b2f", "b2f_v2", "anchor", "static"]

[[experiments]]
design = "appropriateness"
systems = ["b2f", "anchor"]
derangement_seed = 4

[catch]
clips = 1

[presentation]
main_trials = 4
catch_trials = 1
seed = 5

[texts.consent]
researcher = "Bench"
contact = "bench@example.org"
approval = "none"

[render]
width = 96
height = 96
inset_size = 40
inset_margin = 4
inset_border = 2
label_size = 12
"""


def build_package(root: Path) -> Path:
    """The issue-29 test package of tests/test_study_build_systems.py, built from scratch."""
    import torch

    from b2f.inference.face_generator import DEFAULT_CHECKPOINT
    from b2f.model.checkpoint import load_checkpoint, save_checkpoint
    from b2f.synth.world import generate_world
    from study.stimuli.builder import build_study

    generate_world(root / "world", 5, seed=3, duration_s=1.5, progress=False)
    ck = load_checkpoint(DEFAULT_CHECKPOINT)
    g = torch.Generator().manual_seed(0)
    model = {k: v + 0.05 * v.std() * torch.randn(v.shape, generator=g)
             if v.is_floating_point() and v.numel() > 1 else v for k, v in ck["model"].items()}
    save_checkpoint(root / "v2.pt", kind="b2f", model=model, model_config=ck["model_config"], extra=ck["extra"])
    clips = root / "world" / "motion_data" / "smplx_322" / "synthetic"
    (root / "study.toml").write_text(STUDY.format(
        paths=", ".join(f'"{clips}/clip_0000{i}.npy"' for i in range(5)), style=f"{clips}/clip_00004.npy",
        world=root / "world"))
    return build_study(root / "study.toml", root / "pkg", workers=2, progress=False).out_dir


def _name(key: tuple) -> str:
    last = "~".join(sorted(key[2])) if isinstance(key[2], frozenset) else key[2]
    return f"{key[0]}/{key[1]}/{last}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--package", type=Path, help="a built package with a tournament (default: build the test one)")
    p.add_argument("--sims", type=int, default=20, help="simulated studies per N (the command's default 20)")
    p.add_argument("--old-sims", type=int, help="simulated studies per N for the pre-issue search (default --sims)")
    p.add_argument("--check-sizes", default="8,32,128", help="N at which to compare with the report's 2,000")
    p.add_argument("--json", type=Path, required=True)
    a = p.parse_args(argv)

    from study.simulate.observer import ObserverSettings
    from toolkit.predict import main as predict_main
    from toolkit.predict_observers import SIZES
    from toolkit.predict_power import (
        SubsampledPower,
        search_resamples,
        simulated_power,
        smallest_size,
    )
    from toolkit.predict_systems import design_experiments, predict_systems

    out: dict = {"load_before": os.getloadavg(), "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        if a.package is None:
            t = time.perf_counter()
            package = build_package(Path(tmp))
            out["build_s"] = time.perf_counter() - t
        else:
            package = a.package
        exps = design_experiments(package)
        cfg = ObserverSettings()

        t, c = time.perf_counter(), time.process_time()
        new = predict_systems(package, sims=a.sims)
        out["after_s"], out["after_cpu_s"] = time.perf_counter() - t, time.process_time() - c
        keys = ([(r.experiment, r.question, frozenset((r.system, r.other))) for r in new.separation.itertuples()]
                + [(r.experiment, r.question, r.system) for r in new.appropriateness.itertuples()])
        after = dict(zip(keys, [*new.separation["n_for_80_power"], *new.appropriateness["n_for_80_power"]],
                         strict=True))

        t, c = time.perf_counter(), time.process_time()
        predict_main([str(package), "--out", str(Path(tmp) / "predicted"), "--sims", str(a.sims)])
        out["command_s"], out["command_cpu_s"] = time.perf_counter() - t, time.process_time() - c

        old_sims = a.old_sims or a.sims
        cache: dict[int, dict] = {}

        def old_power(n: int) -> dict:
            if n not in cache:
                cache[n] = simulated_power(package, n, settings=cfg, experiments=exps, sims=old_sims, seed=0, n_boot=200)
            return cache[n]

        t, c = time.perf_counter(), time.process_time()
        before = {k: smallest_size(old_power, k, SIZES) for k in keys}
        out["before_s"], out["before_cpu_s"] = time.perf_counter() - t, time.process_time() - c
        out["before_sims"] = old_sims
        out["before_sizes_probed"] = sorted(cache)

        resamples = search_resamples(package, exps)
        search = SubsampledPower(package, SIZES[-1], settings=cfg, experiments=exps, sims=a.sims, seed=0, n_boot=resamples)
        report = SubsampledPower(package, SIZES[-1], settings=cfg, experiments=exps, sims=a.sims, seed=0, n_boot=2000)
        diffs, rows = [], []
        for n in (int(x) for x in a.check_sizes.split(",")):
            s, r = search(n), report(n)
            for k in r:
                diffs.append(abs(s[k] - r[k]))
                rows.append({"n": n, "key": _name(k), "search": s[k], "report": r[k]})
        out.update({
            "sims": a.sims, "resamples": resamples, "load_after": os.getloadavg(),
            "answers": [{"key": _name(k), "before": before[k], "after": None if after[k] is None or
                         str(after[k]) == "<NA>" else int(after[k])} for k in keys],
            "agreement": {"mean_abs_diff": float(np.mean(diffs)), "max_abs_diff": float(np.max(diffs)),
                          "one_share_se_at_0.5": 0.5 / np.sqrt(a.sims), "rows": rows}})
    a.json.write_text(json.dumps(out, indent=1, default=str))
    print(f"before (per-N simulation, {old_sims} sims, 200 resamples): {out['before_s']:.1f} s "
          f"({out['before_cpu_s']:.1f} s CPU); after (predict_systems, {a.sims} sims, {resamples} resamples): "
          f"{out['after_s']:.1f} s ({out['after_cpu_s']:.1f} s CPU); whole command {out['command_s']:.1f} s "
          f"({out['command_cpu_s']:.1f} s CPU); load {out['load_before'][0]:.1f} -> {out['load_after'][0]:.1f} "
          f"on {out['cpus']} CPUs")
    for row in out["answers"]:
        print(f"  {row['key']:<45} N for 80 %: before {row['before']}, after {row['after']}")
    ag = out["agreement"]
    print(f"search vs the report's 2,000 resamples at N = {a.check_sizes}: mean |share diff| "
          f"{ag['mean_abs_diff']:.3f}, max {ag['max_abs_diff']:.3f} (one share's SE at 0.5: {ag['one_share_se_at_0.5']:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
