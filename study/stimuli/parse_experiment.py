"""``[[experiments]]``: the paper's method-vs-baseline experiments (presets or conditions), and
the multi-system designs (``study.stimuli.systems``)."""

from __future__ import annotations

from study.manifest.fields import Table
from study.stimuli.config import CONDITIONS, PRESETS, ExperimentConfig
from study.stimuli.parse_style import parse_style
from study.stimuli.systems import parse_design_experiment
from study.stimuli.toml_values import clip_ids, clip_pairs, ident


def parse_experiment(t: Table, index: int) -> ExperimentConfig:
    if t.has("design"):  # a multi-system design (tournament / appropriateness)
        return parse_design_experiment(t, index)
    preset = t.get("preset", str, default=None)
    if preset is not None:
        if preset not in PRESETS:
            raise t.error(f"unknown experiment preset {preset!r} (known presets: {', '.join(PRESETS)}; "
                          "or give method = ... and baseline = ... instead)", "preset")
        for key in ("method", "baseline"):
            if t.has(key):
                raise t.error(f"a preset fixes the conditions; remove {key!r} or the preset", key)
        method, baseline = PRESETS[preset]
    else:
        method, baseline = t.get("method", str), t.get("baseline", str)
    for key, cond in (("method", method), ("baseline", baseline)):
        if cond not in CONDITIONS:
            raise t.error(f"unknown condition {cond!r} (known: {', '.join(CONDITIONS)})", key)
    if method == baseline:
        raise t.error(f"method and baseline are both {method!r}", "baseline")
    name = ident(t, "name", t.get("name", str, default=preset or f"experiment{index + 1}"))
    clips = clip_ids(t)
    der = clip_pairs(t)
    der_seed = t.get("derangement_seed", int, default=None)
    if (der is not None or der_seed is not None) and "misaligned" not in (method, baseline):
        raise t.error("a derangement only applies to experiments with the 'misaligned' condition",
                      "derangement" if der is not None else "derangement_seed")
    style_t = t.sub("style")
    style = parse_style(style_t) if style_t is not None else None
    t.done()
    return ExperimentConfig(name=name, preset=preset, method=method, baseline=baseline, clips=clips,
                            derangement=der, derangement_seed=der_seed, style=style)


def parse_experiments(top: Table) -> tuple[ExperimentConfig, ...]:
    """``[[experiments]]``: at least one, with distinct names."""
    raw_exps = top.get("experiments", list)
    if not raw_exps:
        raise top.error("at least one [[experiments]] table is needed", "experiments")
    experiments = tuple(parse_experiment(top.child(e, f"experiments[{i}]"), i) for i, e in enumerate(raw_exps))
    names = [e.name for e in experiments]
    if len(set(names)) != len(names):
        raise top.error(f"experiment names must be distinct, got {names}", "experiments")
    return experiments
