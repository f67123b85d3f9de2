"""The study-level tables of the study file: ``[study]``, ``[model]``, ``[presentation]``,
``[[questions]]``, ``[scale]``, ``[texts]``, ``[audit]`` and ``[render]``."""

from __future__ import annotations

import re
from dataclasses import fields
from typing import Any

from b2f.model.embedded import EMBEDDED_B2F
from contracts.responses import SCALE_VALUES
from study.manifest.fields import Table
from study.manifest.model import (
    CONSENT_KEYS,
    TEXT_PLACEHOLDERS,
    Presentation,
    Question,
    ScaleOption,
    StudyTexts,
)
from study.stimuli.config import (
    DEFAULT_QUESTIONS,
    DEFAULT_SCALE,
    AuditConfig,
    InstructedConfig,
    ModelConfig,
)
from study.stimuli.toml_values import default_or_path, ident, resolve_path


def parse_study_table(st: Table) -> dict[str, Any]:
    """``[study]``: id, title, description, seed, exclude_studies, pilot (as ``StudyConfig`` fields)."""
    study_id = ident(st, "id", st.get("id", str))
    title = st.get("title", str)
    description = st.get("description", str, default="")
    seed = st.get("seed", int, default=0)
    exclude = st.get("exclude_studies", list, default=[])
    if not all(isinstance(x, str) and x for x in exclude):
        raise st.error("expected a list of study ids", "exclude_studies")
    pilot = st.get("pilot", bool, default=False)
    st.done()
    return {"id": study_id, "title": title, "description": description, "seed": seed,
            "exclude_studies": tuple(exclude), "pilot": pilot}


def parse_model(mt: Table | None) -> ModelConfig:
    """``[model]``: checkpoint and converter paths (``"default"`` = embedded), the device and the
    captured faces' ARKit -> FLAME map ``arkit_map`` (a ``mat_final.npy``; ``"default"`` = none)."""
    if mt is None:
        return ModelConfig()
    model = ModelConfig(checkpoint=default_or_path(mt, "checkpoint", EMBEDDED_B2F),
                        converter=default_or_path(mt, "converter"),
                        device=mt.get("device", str, default="cpu"),
                        arkit_map=default_or_path(mt, "arkit_map"))
    mt.done()
    return model


def parse_presentation(t: Table | None, seed: int, instructed: InstructedConfig) -> Presentation:
    if t is None:
        return Presentation(seed=seed, instructed_trials=instructed.count if instructed.enabled else 0)
    main = t.get("main_trials", int, default=8)
    catch = t.get("catch_trials", int, default=2)
    default_instr = instructed.count if instructed.enabled else 0
    instr = t.get("instructed_trials", int, default=default_instr)
    if main < 1 or catch < 0 or instr < 0:
        raise t.error("main_trials must be >= 1, catch_trials and instructed_trials >= 0")
    if instr and not instructed.enabled:
        raise t.error("instructed trials need [instructed] enabled = true", "instructed_trials")
    positions = t.get("catch_positions", (str, list), default="random")
    if isinstance(positions, str):
        if positions != "random":
            raise t.error(f"expected \"random\" or a list of 1-based positions, got {positions!r}",
                          "catch_positions")
        positions = None
    else:
        total = main + catch + instr
        if (len(positions) != catch + instr or len(set(positions)) != len(positions)
                or not all(isinstance(v, int) and 1 <= v <= total for v in positions)):
            raise t.error(f"expected {catch + instr} distinct positions in 1..{total}, got {positions}",
                          "catch_positions")
        positions = list(positions)
    p = Presentation(
        main_trials=main, catch_trials=catch, instructed_trials=instr,
        seed=t.get("seed", int, default=seed),
        randomize_order=t.get("randomize_order", bool, default=True),
        randomize_sides=t.get("randomize_sides", bool, default=True),
        catch_positions=positions,
        resume_hours=t.get("resume_hours", float, default=24.0),
        end_after_problems=t.get("end_after_problems", int, default=None),
    )
    if p.resume_hours <= 0:
        raise t.error(f"must be a positive number of hours, got {p.resume_hours}", "resume_hours")
    if p.end_after_problems is not None and p.end_after_problems < 1:
        raise t.error(f"must be >= 1, got {p.end_after_problems}", "end_after_problems")
    t.done()
    return p


def parse_questions(top: Table) -> tuple[Question, ...]:
    """``[[questions]]``: distinct ids and their texts (default: the paper's three)."""
    if not top.has("questions"):
        top.seen.add("questions")
        return DEFAULT_QUESTIONS
    raw_q = top.get("questions", list)
    if not raw_q:
        raise top.error("at least one question is needed", "questions")
    qs = []
    for i, q in enumerate(raw_q):
        qt = top.child(q, f"questions[{i}]")
        qs.append(Question(ident(qt, "id", qt.get("id", str)), qt.get("text", str)))
        qt.done()
    if len({q.id for q in qs}) != len(qs):
        raise top.error("question ids must be distinct", "questions")
    return tuple(qs)


def parse_scale(sc: Table | None) -> tuple[ScaleOption, ...]:
    """``[scale]``: the five labels of the fixed scale values (default: the paper's)."""
    if sc is None:
        return DEFAULT_SCALE
    labels = sc.get("labels", list)
    if len(labels) != len(SCALE_VALUES) or not all(isinstance(x, str) and x.strip() for x in labels):
        raise sc.error(f"expected {len(SCALE_VALUES)} non-empty labels (for {', '.join(SCALE_VALUES)})",
                       "labels")
    sc.done()
    return tuple(ScaleOption(v, lab) for v, lab in zip(SCALE_VALUES, labels, strict=True))


_PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


def _text_value(t: Table, key: str) -> str | None:
    """``key = "Markdown"`` or ``key = {file = "PATH"}`` (read now, UTF-8, embedded in the
    manifest); only the known ``{placeholders}`` may appear."""
    if not t.has(key):
        t.seen.add(key)
        return None
    raw = t.get(key, (str, dict))
    if isinstance(raw, dict):
        ft = t.child(raw, key)
        path = resolve_path(ft, "file", ft.get("file", str))
        ft.done()
        if not path.is_file():
            raise ft.error(f"text file {path} not found", "file")
        try:
            raw = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ft.error(f"{path} is not UTF-8 text", "file") from None
    if not raw.strip():
        raise t.error("must not be empty (leave the key out for the default text)", key)
    unknown = sorted({m for m in _PLACEHOLDER.findall(raw) if m not in TEXT_PLACEHOLDERS})
    if unknown:
        raise t.error(f"unknown placeholder {{{unknown[0]}}} (known: "
                      f"{', '.join('{' + n + '}' for n in TEXT_PLACEHOLDERS)})", key)
    return raw


def parse_texts(tt: Table | None) -> StudyTexts:
    """``[texts]``: the ad, instructions and debrief, and ``[texts.consent]`` (its parts, or a
    whole ``text``); each a Markdown string or ``{file = PATH}`` (docs/study_toml.md)."""
    if tt is None:
        return StudyTexts()
    values = {k: _text_value(tt, k) for k in ("ad", "instructions", "debrief")}
    consent: dict[str, str] = {}
    ct = tt.sub("consent")
    if ct is not None:
        for key in CONSENT_KEYS:
            value = _text_value(ct, key)
            if value is not None:
                consent[key] = value
        ct.done()
    tt.done()
    return StudyTexts(**values, consent=consent)


def parse_audit(at: Table | None) -> AuditConfig:
    """``[audit]``: the stimulus audit's thresholds (every key optional, all >= 0)."""
    if at is None:
        return AuditConfig()
    values = {}
    for f in fields(AuditConfig):
        value = at.get(f.name, float, default=f.default)
        if value < 0:
            raise at.error(f"must be >= 0, got {value}", f.name)
        values[f.name] = value
    at.done()
    return AuditConfig(**values)


def parse_render(rt: Table | None) -> dict[str, Any]:
    """``[render]``: kept as given; the builder checks it against ``render.config.RenderConfig``."""
    if rt is None:
        return {}
    rt.seen.update(rt.data)
    return dict(rt.data)
