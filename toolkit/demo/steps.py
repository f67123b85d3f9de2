"""Steps 1-4 and 6 of the demo: data, models, evaluation, the study package, the analysis."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

from contracts.files import sha256_file
from toolkit.demo.cache import StepCache
from toolkit.demo.config import DemoConfig

log = logging.getLogger(__name__)


def make_worlds(cfg: DemoConfig, cache: StepCache) -> tuple[Path, Path]:
    """Training world (``train_clips`` clips) and a separate study world (other seed)."""
    from b2f.synth import generate_world

    world, study_world = cfg.out / "world", cfg.out / "study_world"
    n_study = 2 * cfg.study_clips + 6
    for path, n, seed, secs, name in ((world, cfg.train_clips, cfg.seed, cfg.clip_seconds, "world"),
                                      (study_world, n_study, cfg.seed + 1000, 8.0, "study_world")):
        stamp = cache.stamp(name, n, seed, secs)
        if cache.fresh(name, stamp, path / "world.json"):
            log.info("%s: up to date (%s)", name, path)
            continue
        generate_world(path, n_clips=n, seed=seed, duration_s=secs, overwrite=True)
        cache.done(name, stamp)
    return world, study_world


def train_models(cfg: DemoConfig, cache: StepCache, world: Path) -> tuple[Path, Path]:
    """A ``tiny`` B2F (the shipped default fine-tuned on the training world, see
    :class:`DemoConfig`) and a FLAME->ARKit converter trained on it."""
    from b2f.arkit.training import TrainSettings
    from b2f.arkit.training import run as train_arkit
    from b2f.training.train import TrainConfig, train

    world_stamp = cache.state.get("world", "")
    run_dir = cfg.out / "runs" / "b2f_tiny"
    ckpt = run_dir / "final.pt"
    init = cfg.init_from
    stamp = cache.stamp("b2f", world_stamp, cfg.train_steps, cfg.train_batch, cfg.seed, cfg.finetune_lr,
                        sha256_file(init) if init else "scratch")
    if not cache.fresh("b2f", stamp, ckpt):
        if run_dir.exists():
            shutil.rmtree(run_dir)
        overrides = {"batch_size": cfg.train_batch, **({"lr": cfg.finetune_lr} if init else {})}
        ckpt = Path(train(TrainConfig(data=world, out=run_dir, preset="tiny", steps=cfg.train_steps,
                                      seed=cfg.seed, ckpt_every=max(cfg.train_steps, 1), holdout=0.1,
                                      overrides=overrides, init_from=init)))
        cache.done("b2f", stamp)
    converter = cfg.out / "runs" / "arkit.ckpt"
    stamp = cache.stamp("arkit", world_stamp, cfg.arkit_steps, cfg.seed)
    if not cache.fresh("arkit", stamp, converter):
        train_arkit(converter, data=world, settings=TrainSettings(steps=cfg.arkit_steps, seed=cfg.seed))
        cache.done("arkit", stamp)
    return ckpt, converter


def evaluate_model(cfg: DemoConfig, cache: StepCache, ckpt: Path, study_world: Path) -> Path:
    """The aligned / deranged / static table on the study world's clips (never trained on)."""
    from b2f.evaluation.evaluate import evaluate, format_table, read_csv, write_csv

    out = cfg.out / "evaluation.csv"
    stamp = cache.stamp("evaluate", sha256_file(ckpt), cache.state.get("study_world", ""))
    if not cache.fresh("evaluate", stamp, out):
        write_csv(evaluate([ckpt], study_world, split="all", seed=cfg.seed), out)
        cache.done("evaluate", stamp)
    rows = read_csv(out)
    print("\nB2F on held-out synthetic clips (expression l2 error and std-dev difference; lower is better):")
    print(format_table(rows))
    return out


def _style_clip(study_world: Path, persona: str = "happy") -> Path:
    """A study-world clip with the given persona (else the last clip) as the style reference."""
    metas = sorted((study_world / "meta").rglob("*.json"))
    for meta_path in reversed(metas):
        meta = json.loads(meta_path.read_text())
        if str(meta.get("persona", {}).get("name", meta.get("persona"))).startswith(persona):
            rel = meta_path.relative_to(study_world / "meta").with_suffix(".npy")
            return study_world / "motion_data" / "smplx_322" / rel
    clips = sorted((study_world / "motion_data" / "smplx_322").rglob("*.npy"))
    return clips[-1]


#: real captured clips the demo's study is built from (Bandai Namco Research Motiondataset-1,
#: CC BY-NC 4.0, README and LICENSE beside them), held out of the shipped default's training
DEMO_CLIPS = Path(__file__).parent / "clips"
#: the captured body + face the truth tournament shows (BEAT2, speaker 2 "scott";
#: ``b2f/data/captured/README.md``)
CAPTURED_RECORDING = Path(__file__).resolve().parents[2] / "b2f" / "data" / "captured" / "2_scott_0_1_1.npz"
#: length of the captured windows (s): the tournament shows the recording's last quarter
CAPTURED_WINDOW_S = 6.0


def captured_windows(cfg: DemoConfig, cache: StepCache) -> tuple[list[Path], Path]:
    """The shipped BEAT2 recording cut into 6-s windows (a BEAT2 root in ``DIR/captured``):
    ``(the held-out last quarter's windows, a first-part window for the style)``."""
    from b2f.mocap.beat2 import MOTION_DIR, read_split, write_windows

    root = cfg.out / "captured"
    stamp = cache.stamp("captured", sha256_file(CAPTURED_RECORDING), CAPTURED_WINDOW_S)
    if not cache.fresh("captured", stamp, root / "train_test_split.csv"):
        shutil.rmtree(root, ignore_errors=True)
        write_windows(CAPTURED_RECORDING, root, seconds=CAPTURED_WINDOW_S, test_fraction=0.25)
        cache.done("captured", stamp)
    split = read_split(root)
    test = [root / MOTION_DIR / f"{i}.npz" for i, kind in split.items() if kind == "test"]
    train = [root / MOTION_DIR / f"{i}.npz" for i, kind in split.items() if kind == "train"]
    return test, train[0]


#: the demo's study file (``write_study_toml`` fills it in)
STUDY_TEMPLATE = """# Written by `b2f demo`: the paper's two experiments on real captured motion (Bandai Namco
# Research Motiondataset-1, CC BY-NC 4.0), with a synthetic clip's face as the style reference.
[study]
id = "b2f-demo"
title = "Character animation study (demo)"
seed = {seed}

[model]
checkpoint = "{ckpt}"
converter = "{converter}"

[clips]
paths = [{clip_paths}]
main = {n_main}
duration_s = {stimulus_seconds}
offset_s = 0.5

[style]
clip = "{style}"

[[experiments]]
preset = "static"
clips = {bandai_ids}

[[experiments]]
preset = "misaligned"
derangement_seed = 7
clips = {bandai_ids}

# GENEA's natural-motion anchor: the captured face (BEAT2) beside B2F and a static face, on
# the captured bodies of the recording's held-out last quarter; B2F is the shipped `captured`
# checkpoint (fine-tuned on the recording's first three quarters), styled by the same speaker
[systems.truth]
kind = "truth"
[systems.b2f]
checkpoint = "{captured_ckpt}"
[systems.static]
kind = "static"

[[experiments]]
name = "captured"
design = "tournament"
systems = ["truth", "b2f", "static"]
clips = {captured_ids}
[experiments.style]
clip = "{captured_style}"

[catch]
clips = 2
hold_frames = 30

[presentation]
main_trials = {study_clips}
catch_trials = 2
seed = 1234

[platforms.prolific]
completion_code = "DEMO0OK"
failed_check_code = "DEMO0NO"

# Placeholders, so that `b2f study check` / `serve` accept the demo: a real study names its own
# researcher, contact address and ethics approval here (docs/study_toml.md, [texts]).
[texts.consent]
researcher = "PLACEHOLDER researcher (b2f demo, not a real study)"
contact = "PLACEHOLDER contact (b2f demo: nobody reads this)"
approval = "PLACEHOLDER ethics approval (b2f demo: none)"

[render]
{render_table}
"""


def write_study_toml(cfg: DemoConfig, study_world: Path, ckpt: Path, converter: Path,
                     captured: tuple[list[Path], Path]) -> Path:
    """The demo's study file: both paper experiments on real captured motion (:data:`DEMO_CLIPS`,
    imported from BVH; the style from a synthetic clip's face), a tournament of the captured face,
    B2F and a static face on captured body + face windows (``captured``, :func:`captured_windows`),
    step catch trials, small videos, and consent parts that say they are placeholders."""
    from b2f.model.embedded import resolve_b2f_checkpoint
    from render.config import RenderConfig

    bvh = sorted(DEMO_CLIPS.glob("*.bvh"))
    main_bvh, rest_bvh = bvh[: cfg.study_clips], bvh[cfg.study_clips:]
    windows, captured_style = captured
    pool = [*main_bvh, *windows, *rest_bvh]  # main clips first, then the catch and practice clips
    style = _style_clip(study_world)
    rc = RenderConfig.for_size(cfg.render_size, cfg.render_size)
    render_table = "\n".join(f"{k} = {getattr(rc, k)}" for k in
                              ("width", "height", "inset_size", "inset_margin", "inset_border",
                               "label_size", "divider"))
    text = STUDY_TEMPLATE.format(seed=cfg.seed, ckpt=ckpt.resolve(), converter=converter.resolve(),
                                 clip_paths=", ".join(f'"{p.resolve()}"' for p in pool),
                                 n_main=len(main_bvh) + len(windows), study_clips=cfg.study_clips,
                                 bandai_ids=json.dumps([p.stem for p in main_bvh]),
                                 captured_ids=json.dumps([p.stem for p in windows]),
                                 captured_style=captured_style.resolve(),
                                 captured_ckpt=resolve_b2f_checkpoint("captured"),
                                 stimulus_seconds=cfg.stimulus_seconds, style=style.resolve(),
                                 render_table=render_table)
    path = cfg.out / "study.toml"
    path.write_text(text)
    return path


def build_package(cfg: DemoConfig, study_toml: Path) -> Path:
    from study.stimuli.builder import build_study

    package = cfg.out / "study"
    result = build_study(study_toml, package, workers=cfg.workers)
    log.info("study package: %d videos rendered, %d reused", result.rendered, result.reused)
    return package


def audit_and_predict(cfg: DemoConfig, package: Path, cache: StepCache | None = None) -> tuple[Path, Path]:
    """The stimulus audit of the package and the model observer's predicted result (with N for
    80 % power), written to ``PKG/audit/`` and ``DIR/prediction/prediction.csv``; the predicted
    ranking of the captured-face tournament in ``DIR/prediction/ranking.csv``. Skipped (with
    ``cache``) when the package's manifest, the study file and the settings are those of the last
    run and its files are there."""
    from contracts.files import atomic_write_text
    from study.audit import write_audit
    from toolkit.predict import format_prediction, predict
    from toolkit.predict_systems import format_systems, predict_systems

    out = cfg.out / "prediction" / "prediction.csv"
    audit_csv = package / "audit" / "audit.csv"
    manifest = json.loads((package / "manifest.json").read_text())
    manifest.pop("built_at", None)  # a rebuild that renders nothing writes the same package but this
    stamp = StepCache.stamp("audit", manifest, sha256_file(cfg.out / "study.toml"), cfg.participants_per_experiment,
                            cfg.seed)
    if cache is not None and cache.fresh("audit", stamp, audit_csv, out, out.with_name("ranking.csv")):
        print(f"\nAudit and predicted result up to date: {audit_csv.parent}, {out}")
        return audit_csv.parent, out
    paths = write_audit(package)
    table = predict(package, participants=cfg.participants_per_experiment * 4, seed=cfg.seed)
    atomic_write_text(out, table.to_csv(index=False, lineterminator="\n", float_format="%.4g"))
    print("\nPredicted by the model observer (not people), from the stimulus audit:")
    print(format_prediction(table))
    # the search's resamples are the fewest its Holm steps need (toolkit.predict_power.search_resamples)
    multi = predict_systems(package, participants=cfg.participants_per_experiment * 4, seed=cfg.seed, sims=4,
                            n_boot=300)
    atomic_write_text(out.with_name("ranking.csv"),
                      multi.ranking.to_csv(index=False, lineterminator="\n", float_format="%.4g"))
    print(format_systems(multi, 256))
    if cache is not None:
        cache.done("audit", stamp)
    return paths["csv"].parent, out


def analyze(cfg: DemoConfig, responses: Path, package: Path) -> Path:
    """The analysis report, with the package's designs (the tournament's ranking)."""
    from analysis.report import write_report

    out = cfg.out / "analysis"
    write_report(responses, out, seed=cfg.seed, manifest=package)
    return out
