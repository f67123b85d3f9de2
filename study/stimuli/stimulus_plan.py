"""Which side-by-side videos a study needs: every pair in both side orders (pure planning).

A *side* is a condition applied to a body clip:

* ``aligned``: the clip's body with the B2F face generated from that body;
* ``misaligned``: the clip's body with the face generated from the derangement partner's body;
* ``static``: the clip's body with a static neutral face (all ARKit weights 0);
* ``step``: the clip's body held and changed every ``hold_frames`` frames, static neutral face.

Each face depends on a style reference; ``style`` names the resolved style (``"study"`` for the
study's reference, else the experiment's name when it overrides the style).
"""

from __future__ import annotations

from study.stimuli.clip_plan import ClipPlan, experiment_clips
from study.stimuli.config import StudyConfig
from study.stimuli.stimulus_jobs import StimulusJob, both_orders, side
from study.stimuli.tournament import plan_design


def plan_stimuli(config: StudyConfig, plan: ClipPlan,
                 derangements: dict[str, dict[str, str]]) -> tuple[list[StimulusJob], StimulusJob]:
    """Every stimulus of the study and the practice trial.

    Parameters
    ----------
    derangements : experiment name -> derangement, for experiments with a ``misaligned`` side.

    Returns
    -------
    (stimuli, practice): main pairs per experiment and clip, step catches and instructed catches
    (shared by all experiments, ``experiment=None``), each in both side orders; the practice trial
    with the method on side A.
    """
    jobs: list[StimulusJob] = []
    for exp in config.experiments:
        style = "study" if exp.style is None else f"experiment:{exp.name}"
        der = derangements.get(exp.name)
        if exp.design != "pairwise":  # tournament / appropriateness: pairs of systems
            jobs += plan_design(config, exp, experiment_clips(config, exp, plan), style, der)
            continue
        for clip in experiment_clips(config, exp, plan):
            jobs += both_orders(f"{exp.name}:{clip}", exp.name, "main", clip,
                                side(exp.method, clip, style, der), side(exp.baseline, clip, style, der))
    for ref in plan.catch:
        jobs += both_orders(f"catch:{ref.id}", None, "catch", ref.id,
                            side("aligned", ref.id, "study", None), side("step", ref.id, "study", None))
    if config.instructed.enabled:
        text = config.instruction_text()
        expected = {q.id: config.instructed.answer for q in config.questions}
        for ref in plan.instructed:
            jobs += both_orders(f"instructed:{ref.id}", None, "instructed", ref.id,
                                side("aligned", ref.id, "study", None),
                                side(config.instructed.baseline, ref.id, "study", None),
                                instruction=text, expected=expected)
    p = plan.practice
    practice = StimulusJob("practice", None, "practice", p.id, side("aligned", p.id, "study", None),
                           side(config.practice.baseline, p.id, "study", None), "A",
                           config.practice.baseline)
    return jobs, practice
