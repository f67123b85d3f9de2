"""The manifest's ``stimuli``: each record read and checked against the study's experiments and
questions (``study.manifest.reader`` calls it)."""

from __future__ import annotations

from contracts.responses import KINDS, SCALE_VALUES, SIDES
from study.manifest.fields import Fields
from study.manifest.model import Experiment, Stimulus, StudyInfo


def read_stimuli(top: Fields, experiments: list[Experiment], study: StudyInfo) -> list[Stimulus]:
    """Every ``stimuli[i]`` (ids distinct)."""
    exp_names = {e.name for e in experiments}
    question_ids = {q.id for q in study.questions}
    out: list[Stimulus] = []
    ids: set[str] = set()
    for i, item in enumerate(top.get("stimuli", list)):
        s = top.child(item, f"stimuli[{i}]")
        sid = s.text("id")
        if sid in ids:
            raise s.error(f"duplicate stimulus id {sid!r}", "id")
        ids.add(sid)
        out.append(_stimulus(s, sid, exp_names, question_ids))
    return out


def _stimulus(s: Fields, sid: str, exp_names: set[str], question_ids: set[str]) -> Stimulus:
    kind = s.text("kind")
    if kind not in KINDS:
        raise s.error(f"expected one of {list(KINDS)}, got {kind!r}", "kind")
    experiment = s.get("experiment", str, nullable=True)
    if experiment is not None and experiment not in exp_names:
        raise s.error(f"unknown experiment {experiment!r}", "experiment")
    if kind == "main" and experiment is None:
        raise s.error("a main stimulus belongs to an experiment", "experiment")
    method_side = s.text("method_side")
    if method_side not in SIDES:
        raise s.error(f"expected 'A' or 'B', got {method_side!r}", "method_side")
    side_a, side_b = s.text("side_a"), s.text("side_b")
    baseline = s.text("baseline")
    if (side_b if method_side == "A" else side_a) != baseline:
        raise s.error(f"{baseline!r} is not the condition on the non-method side "
                      f"({side_a!r} | {side_b!r}, method on {method_side})", "baseline")
    sha = s.sha256("sha256")
    expected = _expected(s, question_ids) if kind == "instructed" else None
    return Stimulus(
        id=sid,
        pair=s.text("pair"),
        experiment=experiment,
        kind=kind,
        clip=s.text("clip"),
        side_a=side_a,
        side_b=side_b,
        method_side=method_side,
        baseline=baseline,
        file=s.rel_path("file"),
        poster=s.rel_path("poster", nullable=True),
        duration_s=s.number("duration_s"),
        frames=s.integer("frames", minimum=1),
        fps=s.integer("fps", minimum=1),
        width=s.integer("width", minimum=2),
        height=s.integer("height", minimum=2),
        bytes=s.integer("bytes", minimum=0),
        sha256=sha,
        expected=expected,
        instruction=s.get("instruction", str, default=None, nullable=True),
    )


def _expected(s: Fields, question_ids: set[str]) -> dict[str, str]:
    """An instructed catch's ``expected``: question id -> the scale value asked for."""
    expected = s.str_map("expected")
    for q, v in expected.items():
        if q not in question_ids:
            raise s.error("not a question of this study", f"expected.{q}")
        if v not in SCALE_VALUES:
            raise s.error(f"{v!r} is not a scale value", f"expected.{q}")
    return expected
