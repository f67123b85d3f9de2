"""The study file (TOML): parsed into dataclasses with validation.

``docs/study_toml.md`` is the reference of every table and key; ``examples/study.toml`` is a
commented example. Every error is a ``ValueError`` naming the file, the table and the key; unknown
keys, unknown presets and unknown conditions are errors, never silently ignored. Relative paths are
resolved against the study file's folder.

This module reads only the TOML file and lists clip folders; loading clips and checkpoints is the
builder's job (``study.builder``), which does it for every input before anything is rendered.
"""

from __future__ import annotations

import random
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from study.manifest import SCALE_VALUES, Presentation, Question, ScaleOption

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: conditions a side of a stimulus can show
CONDITIONS: tuple[str, ...] = ("aligned", "static", "misaligned", "step")
#: experiment presets -> (method condition, baseline condition): the paper's two experiments
PRESETS: dict[str, tuple[str, str]] = {
    "static": ("aligned", "static"),
    "misaligned": ("aligned", "misaligned"),
}
#: the paper's three questions (Perceptual Study section) — the defaults
DEFAULT_QUESTIONS: tuple[Question, ...] = (
    Question("naturalness", "Which character's animation looks more natural & realistic?"),
    Question("engagement", "Which character's animation is more engaging & immersive?"),
    Question("expressiveness", "Which character's emotions & intentions are expressed more clearly?"),
)
#: the paper's five-point scale ("Strongly A" ... "No difference" ... "Strongly B")
DEFAULT_SCALE_LABELS: tuple[str, ...] = (
    "Strongly A", "Slightly A", "No difference", "Slightly B", "Strongly B",
)
DEFAULT_INSTRUCTION = "Attention check: for this video, please answer \u201c{label}\u201d to every question."
#: file suffixes of body clips found in a clip folder (Motion-X .npy, or .npz with named keys)
CLIP_SUFFIXES: tuple[str, ...] = (".npy", ".npz")
_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class StyleRef:
    """The facial style reference.

    ``kind`` is ``clip`` (a Motion-X clip's face, optionally frames ``[start, end)``, given by
    ``path`` or by ``clip_id`` of a clip in the pool), ``embedding`` (a saved style embedding file)
    or ``interpolate`` (``a`` and ``b`` mixed at ``ratio``: 0 = ``a``, 1 = ``b``).
    """

    kind: str
    path: Path | None = None
    clip_id: str | None = None
    frames: tuple[int, int] | None = None
    a: StyleRef | None = None
    b: StyleRef | None = None
    ratio: float | None = None

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description (paths as strings) for provenance."""
        if self.kind == "interpolate":
            return {"interpolate": {"a": self.a.describe(), "b": self.b.describe(), "ratio": self.ratio}}
        d: dict[str, Any] = {self.kind: str(self.path) if self.path else None}
        if self.clip_id is not None:
            d = {"clip_id": self.clip_id}
        if self.frames is not None:
            d["frames"] = list(self.frames)
        return d


@dataclass(frozen=True)
class ClipRef:
    """One body clip: its id (unique in the study) and file."""

    id: str
    path: Path


@dataclass(frozen=True)
class ClipsConfig:
    """Where the body clips come from and how they are trimmed.

    The *pool* is ``paths`` in the given order, or every clip file under ``directory`` sorted by
    relative path (shuffled with the study seed if ``select = "random"``), or a synthetic world
    (``synthetic_clips`` clips from seed ``synthetic_seed``) written into the package's cache.
    The first ``main`` clips of the pool are the main clips; catch, instructed and practice clips
    come after them unless given explicitly.
    """

    pool: tuple[ClipRef, ...] = ()
    directory: Path | None = None
    synthetic_clips: int | None = None
    synthetic_seed: int = 0
    synthetic_duration_s: float = 10.0
    main: int = 8
    select: str = "first"
    duration_s: float | None = 6.0
    offset_s: float = 0.0


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment: ``method`` vs ``baseline`` (conditions) on ``clips`` (ids; None = all main).

    ``derangement`` (explicit) or ``derangement_seed`` fix the misaligned pairing; ``style``
    overrides the study's style reference for this experiment's faces.
    """

    name: str
    preset: str | None
    method: str
    baseline: str
    clips: tuple[str, ...] | None = None
    derangement: dict[str, str] | None = None
    derangement_seed: int | None = None
    style: StyleRef | None = None

    @property
    def needs_derangement(self) -> bool:
        return "misaligned" in (self.method, self.baseline)


@dataclass(frozen=True)
class CatchConfig:
    """Step-motion catches: the method condition vs ``step`` (pose held ``hold_frames`` frames)."""

    count: int = 2
    paths: tuple[ClipRef, ...] = ()
    hold_frames: int = 30


@dataclass(frozen=True)
class InstructedConfig:
    """Instructed-response catches: a visible instruction burned into the video asks for ``answer``."""

    enabled: bool = False
    count: int = 1
    paths: tuple[ClipRef, ...] = ()
    answer: str = "strongly_a"
    text: str | None = None
    baseline: str = "static"


@dataclass(frozen=True)
class PracticeConfig:
    """The practice trial (``aligned`` vs ``baseline`` on one clip, one side order; always built)."""

    path: ClipRef | None = None
    baseline: str = "static"


@dataclass(frozen=True)
class ModelConfig:
    """B2F and converter checkpoints (``None`` = the embedded default) and the device."""

    checkpoint: Path | None = None
    converter: Path | None = None
    device: str = "cpu"


@dataclass(frozen=True)
class StudyConfig:
    """A whole parsed study file."""

    id: str
    title: str
    source_path: Path
    source_text: str
    style: StyleRef
    clips: ClipsConfig
    experiments: tuple[ExperimentConfig, ...]
    description: str = ""
    seed: int = 0
    model: ModelConfig = field(default_factory=ModelConfig)
    catch: CatchConfig = field(default_factory=CatchConfig)
    instructed: InstructedConfig = field(default_factory=InstructedConfig)
    practice: PracticeConfig = field(default_factory=PracticeConfig)
    questions: tuple[Question, ...] = DEFAULT_QUESTIONS
    scale: tuple[ScaleOption, ...] = tuple(
        ScaleOption(v, lab) for v, lab in zip(SCALE_VALUES, DEFAULT_SCALE_LABELS, strict=True)
    )
    presentation: Presentation = field(default_factory=Presentation)
    platforms: dict[str, dict[str, Any]] = field(default_factory=dict)
    render: dict[str, Any] = field(default_factory=dict)
    exclude_studies: tuple[str, ...] = ()

    @property
    def base_dir(self) -> Path:
        return self.source_path.parent

    def instruction_text(self) -> str:
        """The instructed catch's visible text with the answer's label filled in."""
        label = dict((s.value, s.label) for s in self.scale)[self.instructed.answer]
        return (self.instructed.text or DEFAULT_INSTRUCTION).format(label=label)


# --- parsing helpers ---------------------------------------------------------------------------
class _Table:
    """A TOML table read key by key; ``done()`` rejects the keys nobody asked for."""

    def __init__(self, data: Any, name: str, source: Path):
        self.source, self.name = source, name
        if not isinstance(data, Mapping):
            raise self.error(f"expected a table, got {type(data).__name__}")
        self.data = dict(data)
        self.seen: set[str] = set()

    def error(self, problem: str, key: str | None = None) -> ValueError:
        where = f"[{self.name}]" if self.name else "top level"
        if key is not None:
            where += f" {key}"
        return ValueError(f"{self.source}: {where}: {problem}")

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, types: type | tuple[type, ...], default: Any = ...) -> Any:
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self.error("missing (required)", key)
            return default
        value = self.data[key]
        types_t = types if isinstance(types, tuple) else (types,)
        if float in types_t and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, types_t) or (isinstance(value, bool) and bool not in types_t):
            want = " or ".join(t.__name__ for t in types_t)
            raise self.error(f"expected {want}, got {type(value).__name__} {value!r:.60}", key)
        return value

    def sub(self, key: str, required: bool = False) -> _Table | None:
        if key not in self.data and not required:
            self.seen.add(key)
            return None
        return _Table(self.get(key, dict), f"{self.name}.{key}" if self.name else key, self.source)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            raise self.error(f"unknown key {unknown[0]!r} (known keys: {', '.join(sorted(self.seen))})")


def _ident(table: _Table, key: str, value: str) -> str:
    if not _ID_RE.match(value):
        raise table.error(f"{value!r} must be letters, digits, '_', '-' or '.'", key)
    return value


def _path(table: _Table, key: str, value: str) -> Path:
    if not value.strip():
        raise table.error("empty path", key)
    p = Path(value).expanduser()
    return p if p.is_absolute() else (table.source.parent / p)


def _default_or_path(table: _Table, key: str) -> Path | None:
    value = table.get(key, str, default="default")
    return None if value == "default" else _path(table, key, value)


def _clip_list(table: _Table, key: str) -> tuple[ClipRef, ...]:
    """``key = ["a.npy", {path = "b.npy", id = "walk"}]`` -> clip refs (ids from file stems)."""
    raw = table.get(key, list)
    out = []
    for i, item in enumerate(raw):
        if isinstance(item, str):
            path = _path(table, f"{key}[{i}]", item)
            out.append(ClipRef(_ident(table, f"{key}[{i}]", path.stem), path))
        else:
            t = _Table(item, f"{table.name}.{key}[{i}]", table.source)
            path = _path(t, "path", t.get("path", str))
            cid = _ident(t, "id", t.get("id", str, default=path.stem))
            t.done()
            out.append(ClipRef(cid, path))
    return tuple(out)


def _count_or_paths(table: _Table, key: str, default: int) -> tuple[int, tuple[ClipRef, ...]]:
    """``key = N`` (N clips from the pool) or ``key = [paths...]`` (explicit clips)."""
    if not table.has(key):
        table.seen.add(key)
        return default, ()
    if isinstance(table.data[key], list):
        refs = _clip_list(table, key)
        return len(refs), refs
    n = table.get(key, int)
    if n < 0:
        raise table.error(f"must be >= 0, got {n}", key)
    return n, ()


def _style(table: _Table) -> StyleRef:
    kinds = [k for k in ("clip", "clip_id", "embedding", "interpolate") if table.has(k)]
    if len(kinds) != 1:
        raise table.error("give exactly one of clip = PATH, clip_id = ID, embedding = PATH or "
                          f"[{table.name}.interpolate] (got {kinds or 'none'})")
    kind = kinds[0]
    if kind == "interpolate":
        t = table.sub("interpolate", required=True)
        a, b = _style(t.sub("a", required=True)), _style(t.sub("b", required=True))
        ratio = t.get("ratio", float)
        if not 0.0 <= ratio <= 1.0:
            raise t.error(f"must be in [0, 1], got {ratio}", "ratio")
        t.done()
        table.done()
        return StyleRef("interpolate", a=a, b=b, ratio=ratio)
    frames = None
    if table.has("frames"):
        fr = table.get("frames", list)
        if (len(fr) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in fr)
                or not 0 <= fr[0] < fr[1]):
            raise table.error(f"expected [start, end) frame indices with 0 <= start < end, got {fr}", "frames")
        frames = (fr[0], fr[1])
    if kind == "embedding" and frames is not None:
        raise table.error("frames apply to a clip, not to an embedding", "frames")
    if kind == "clip_id":
        ref = StyleRef("clip", clip_id=_ident(table, "clip_id", table.get("clip_id", str)), frames=frames)
    else:
        ref = StyleRef(kind, path=_path(table, kind, table.get(kind, str)), frames=frames)
    table.done()
    return ref


def _experiment(t: _Table, index: int) -> ExperimentConfig:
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
    name = _ident(t, "name", t.get("name", str, default=preset or f"experiment{index + 1}"))
    clips = t.get("clips", list, default=None)
    if clips is not None:
        if not clips or not all(isinstance(c, str) for c in clips) or len(set(clips)) != len(clips):
            raise t.error("expected a non-empty list of distinct clip ids", "clips")
        clips = tuple(clips)
    der = t.get("derangement", dict, default=None)
    if der is not None:
        if not all(isinstance(v, str) for v in der.values()):
            raise t.error("expected a table of clip id = clip id", "derangement")
        der = dict(der)
    der_seed = t.get("derangement_seed", int, default=None)
    if (der is not None or der_seed is not None) and "misaligned" not in (method, baseline):
        raise t.error("a derangement only applies to experiments with the 'misaligned' condition",
                      "derangement" if der is not None else "derangement_seed")
    style_t = t.sub("style")
    style = _style(style_t) if style_t is not None else None
    t.done()
    return ExperimentConfig(name=name, preset=preset, method=method, baseline=baseline, clips=clips,
                            derangement=der, derangement_seed=der_seed, style=style)


def _platforms(t: _Table | None) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    if t is None:
        return out
    p = t.sub("prolific")
    if p is not None:
        out["prolific"] = {
            "completion_code": p.get("completion_code", str),
            "failed_check_code": p.get("failed_check_code", str),
        }
        url = p.get("completion_url", str, default=None)
        if url is not None:
            if "{code}" not in url:
                raise p.error("must contain {code}", "completion_url")
            out["prolific"]["completion_url"] = url
        p.done()
    m = t.sub("mturk")
    if m is not None:
        reward = m.get("reward", str)
        if not re.fullmatch(r"\d+\.\d\d", reward):
            raise m.error(f"expected dollars as a string like \"1.50\", got {reward!r}", "reward")
        q = m.sub("qualifications")
        quals: dict[str, Any] = {}
        if q is not None:
            rate = q.get("approval_rate", int, default=None)
            if rate is not None and not 0 <= rate <= 100:
                raise q.error(f"must be a percentage 0-100, got {rate}", "approval_rate")
            approved = q.get("number_approved", int, default=None)
            if approved is not None and approved < 0:
                raise q.error(f"must be >= 0, got {approved}", "number_approved")
            locale = q.get("locale", (str, list), default=None)
            if isinstance(locale, list) and not all(isinstance(c, str) and len(c) == 2 for c in locale):
                raise q.error("expected two-letter country codes", "locale")
            quals = {k: v for k, v in (("approval_rate", rate), ("number_approved", approved),
                                       ("locale", locale)) if v is not None}
            q.done()
        mturk = {
            "reward": reward,
            "title": m.get("title", str, default=None),
            "description": m.get("description", str, default=None),
            "keywords": m.get("keywords", str, default=None),
            "assignments": m.get("assignments", int, default=None),
            "duration_minutes": m.get("duration_minutes", int, default=None),
            "lifetime_hours": m.get("lifetime_hours", int, default=None),
            "auto_approval_hours": m.get("auto_approval_hours", int, default=None),
        }
        out["mturk"] = {k: v for k, v in mturk.items() if v is not None} | {"qualifications": quals}
        m.done()
    t.done()
    return out


def _presentation(t: _Table | None, seed: int, instructed: InstructedConfig) -> Presentation:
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
    )
    t.done()
    return p


# --- the entry point ---------------------------------------------------------------------------
def load_study_config(path: str | Path) -> StudyConfig:
    """Parse and validate a study TOML file.

    Raises
    ------
    FileNotFoundError
        if the file is missing.
    ValueError
        for invalid TOML, unknown tables or keys, unknown presets or conditions, or bad values —
        the message names the file, the table and the key.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"{path}: study file not found")
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML ({exc})") from None
    top = _Table(data, "", path)

    st = top.sub("study", required=True)
    study_id = _ident(st, "id", st.get("id", str))
    title = st.get("title", str)
    description = st.get("description", str, default="")
    seed = st.get("seed", int, default=0)
    exclude = st.get("exclude_studies", list, default=[])
    if not all(isinstance(x, str) and x for x in exclude):
        raise st.error("expected a list of study ids", "exclude_studies")
    st.done()

    mt = top.sub("model")
    model = ModelConfig()
    if mt is not None:
        model = ModelConfig(checkpoint=_default_or_path(mt, "checkpoint"),
                            converter=_default_or_path(mt, "converter"),
                            device=mt.get("device", str, default="cpu"))
        mt.done()

    style = _style(top.sub("style", required=True))
    clips = _clips(top.sub("clips", required=True))

    raw_exps = top.get("experiments", list)
    if not raw_exps:
        raise top.error("at least one [[experiments]] table is needed", "experiments")
    experiments = tuple(_experiment(_Table(e, f"experiments[{i}]", path), i) for i, e in enumerate(raw_exps))
    names = [e.name for e in experiments]
    if len(set(names)) != len(names):
        raise top.error(f"experiment names must be distinct, got {names}", "experiments")

    ct = top.sub("catch")
    catch = CatchConfig()
    if ct is not None:
        count, paths = _count_or_paths(ct, "clips", 2)
        hold = ct.get("hold_frames", int, default=30)
        if hold < 1:
            raise ct.error(f"must be >= 1, got {hold}", "hold_frames")
        catch = CatchConfig(count=count, paths=paths, hold_frames=hold)
        ct.done()

    it = top.sub("instructed")
    instructed = InstructedConfig()
    if it is not None:
        count, paths = _count_or_paths(it, "clips", 1)
        answer = it.get("answer", str, default="strongly_a")
        if answer not in SCALE_VALUES:
            raise it.error(f"unknown answer {answer!r} (one of {', '.join(SCALE_VALUES)})", "answer")
        baseline = it.get("baseline", str, default="static")
        if baseline not in ("static", "step"):
            raise it.error(f"expected \"static\" or \"step\", got {baseline!r}", "baseline")
        instructed = InstructedConfig(enabled=it.get("enabled", bool, default=True), count=count,
                                      paths=paths, answer=answer, text=it.get("text", str, default=None),
                                      baseline=baseline)
        if instructed.text is not None and "{label}" not in instructed.text and "{" in instructed.text:
            raise it.error("the only placeholder allowed is {label}", "text")
        it.done()

    pt = top.sub("practice")
    practice = PracticeConfig()
    if pt is not None:
        clip = pt.get("clip", str, default=None)
        ref = None
        if clip is not None:
            cpath = _path(pt, "clip", clip)
            ref = ClipRef(_ident(pt, "clip", cpath.stem), cpath)
        baseline = pt.get("baseline", str, default="static")
        if baseline not in ("static", "step"):
            raise pt.error(f"expected \"static\" or \"step\", got {baseline!r}", "baseline")
        practice = PracticeConfig(path=ref, baseline=baseline)
        pt.done()

    questions = DEFAULT_QUESTIONS
    if top.has("questions"):
        raw_q = top.get("questions", list)
        if not raw_q:
            raise top.error("at least one question is needed", "questions")
        qs = []
        for i, q in enumerate(raw_q):
            qt = _Table(q, f"questions[{i}]", path)
            qs.append(Question(_ident(qt, "id", qt.get("id", str)), qt.get("text", str)))
            qt.done()
        if len({q.id for q in qs}) != len(qs):
            raise top.error("question ids must be distinct", "questions")
        questions = tuple(qs)
    else:
        top.seen.add("questions")

    scale = StudyConfig.__dataclass_fields__["scale"].default
    sc = top.sub("scale")
    if sc is not None:
        labels = sc.get("labels", list)
        if len(labels) != len(SCALE_VALUES) or not all(isinstance(x, str) and x.strip() for x in labels):
            raise sc.error(f"expected {len(SCALE_VALUES)} non-empty labels (for {', '.join(SCALE_VALUES)})",
                           "labels")
        scale = tuple(ScaleOption(v, lab) for v, lab in zip(SCALE_VALUES, labels, strict=True))
        sc.done()

    presentation = _presentation(top.sub("presentation"), seed, instructed)
    if presentation.catch_trials > catch.count:
        raise ValueError(f"{path}: [presentation] catch_trials: {presentation.catch_trials} per participant "
                         f"but [catch] has only {catch.count} clips")
    if presentation.instructed_trials > (instructed.count if instructed.enabled else 0):
        raise ValueError(f"{path}: [presentation] instructed_trials: more than [instructed] provides")
    platforms = _platforms(top.sub("platforms"))
    rt = top.sub("render")
    render = dict(rt.data) if rt is not None else {}
    if rt is not None:
        rt.seen.update(rt.data)  # checked against render.config.RenderConfig by validate_render
    top.done()
    return StudyConfig(
        id=study_id, title=title, description=description, seed=seed, source_path=path, source_text=text,
        model=model, style=style, clips=clips, experiments=experiments, catch=catch,
        instructed=instructed, practice=practice, questions=questions, scale=scale,
        presentation=presentation, platforms=platforms, render=render, exclude_studies=tuple(exclude),
    )


def _clips(t: _Table) -> ClipsConfig:
    sources = [k for k in ("paths", "directory", "synthetic") if t.has(k)]
    if len(sources) != 1:
        raise t.error(f"give exactly one of paths = [...], directory = PATH or synthetic = {{...}} "
                      f"(got {sources or 'none'})")
    pool: tuple[ClipRef, ...] = ()
    directory = None
    syn_n, syn_seed, syn_dur = None, 0, 10.0
    if sources[0] == "paths":
        pool = _clip_list(t, "paths")
    elif sources[0] == "directory":
        directory = _path(t, "directory", t.get("directory", str))
    else:
        s = t.sub("synthetic", required=True)
        syn_n = s.get("clips", int)
        syn_seed = s.get("seed", int, default=0)
        syn_dur = s.get("duration_s", float, default=10.0)
        if syn_dur <= 0:
            raise s.error(f"must be > 0, got {syn_dur}", "duration_s")
        if syn_n < 2:
            raise s.error(f"must be >= 2, got {syn_n}", "clips")
        s.done()
    main = t.get("main", int, default=8)
    if main < 1:
        raise t.error(f"must be >= 1, got {main}", "main")
    select = t.get("select", str, default="first")
    if select not in ("first", "random"):
        raise t.error(f"expected \"first\" or \"random\", got {select!r}", "select")
    duration = t.get("duration_s", (float, str), default=6.0)
    if isinstance(duration, str):
        if duration != "full":
            raise t.error(f"expected seconds or \"full\", got {duration!r}", "duration_s")
        duration = None
    elif duration <= 0:
        raise t.error(f"must be > 0, got {duration}", "duration_s")
    offset = t.get("offset_s", float, default=0.0)
    if offset < 0:
        raise t.error(f"must be >= 0, got {offset}", "offset_s")
    t.done()
    return ClipsConfig(pool=pool, directory=directory, synthetic_clips=syn_n, synthetic_seed=syn_seed,
                       synthetic_duration_s=syn_dur, main=main, select=select, duration_s=duration, offset_s=offset)


# --- clip plan: which clip plays which role ----------------------------------------------------
@dataclass(frozen=True)
class ClipPlan:
    """The clips of each role, resolved from the pool (ids unique across the study)."""

    main: tuple[ClipRef, ...]
    catch: tuple[ClipRef, ...]
    instructed: tuple[ClipRef, ...]
    practice: ClipRef
    pool: tuple[ClipRef, ...]

    def all_clips(self) -> dict[str, ClipRef]:
        out: dict[str, ClipRef] = {}
        for ref in (*self.pool, *self.main, *self.catch, *self.instructed, self.practice):
            out.setdefault(ref.id, ref)
        return out


def list_clip_dir(directory: Path) -> tuple[ClipRef, ...]:
    """Every clip file under ``directory``, sorted by relative path; ids are the file stems."""
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory}: clip folder not found")
    files = sorted(p for p in directory.rglob("*") if p.suffix in CLIP_SUFFIXES and p.is_file())
    if not files:
        raise ValueError(f"{directory}: no clip files ({', '.join(CLIP_SUFFIXES)}) in this folder")
    return tuple(ClipRef(p.stem, p) for p in files)


def plan_clips(config: StudyConfig, pool: tuple[ClipRef, ...] | None = None) -> ClipPlan:
    """Assign pool clips to roles: main first, then catch, instructed and practice.

    ``pool`` overrides the configured pool (the builder passes the synthetic world's clips).
    """
    src = config.source_path
    if pool is None:
        pool = config.clips.pool if config.clips.directory is None else list_clip_dir(config.clips.directory)
    pool = tuple(pool)
    ids = [c.id for c in pool]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"{src}: [clips]: clip id {dup[0]!r} occurs twice in the pool; give the "
                         "clips explicit ids with paths = [{path = ..., id = ...}]")
    if config.clips.select == "random":
        order = list(pool)
        random.Random(config.seed).shuffle(order)
        pool = tuple(order)
    rest = list(pool)

    def take(n: int, role: str) -> tuple[ClipRef, ...]:
        if n > len(rest):
            raise ValueError(f"{src}: [clips]: the pool has {len(pool)} clips, too few for "
                             f"{config.clips.main} main clips plus {role}")
        got = tuple(rest[:n])
        del rest[:n]
        return got

    main = take(config.clips.main, "no others")
    catch = config.catch.paths or take(config.catch.count, f"{config.catch.count} catch clips")
    instructed: tuple[ClipRef, ...] = ()
    if config.instructed.enabled:
        instructed = config.instructed.paths or take(config.instructed.count,
                                                     f"{config.instructed.count} instructed clips")
    if config.practice.path is not None:
        practice = config.practice.path
    elif rest:
        practice = rest[0]
    else:
        practice = (catch or main)[0]
    plan = ClipPlan(main=main, catch=catch, instructed=instructed, practice=practice, pool=pool)

    # clip ids must name one file each across all roles
    by_id: dict[str, Path] = {}
    for ref in (*main, *catch, *instructed, practice):
        if by_id.setdefault(ref.id, ref.path) != ref.path:
            raise ValueError(f"{src}: clip id {ref.id!r} names two files ({by_id[ref.id]} and {ref.path})")
    main_ids = {c.id for c in main}
    for role, refs in (("[catch] clips", catch), ("[instructed] clips", instructed)):
        clash = [c.id for c in refs if c.id in main_ids]
        if clash:
            raise ValueError(f"{src}: {role}: {clash[0]!r} is also a main clip (catch trials use clips of their own)")
    for exp in config.experiments:
        clips = exp.clips if exp.clips is not None else tuple(c.id for c in main)
        unknown = [c for c in clips if c not in main_ids]
        if unknown:
            raise ValueError(f"{src}: experiment {exp.name!r}: clips: {unknown[0]!r} is not a main clip "
                             f"(main clips: {', '.join(sorted(main_ids))})")
        if len(clips) < config.presentation.main_trials:
            raise ValueError(f"{src}: experiment {exp.name!r}: {len(clips)} clips but "
                             f"[presentation] main_trials = {config.presentation.main_trials}")
        if exp.needs_derangement and len(clips) < 2:
            raise ValueError(f"{src}: experiment {exp.name!r}: a derangement needs at least 2 clips")
    known = {c.id for c in pool} | set(by_id)
    for where, ref in style_refs(config):
        if ref.clip_id is not None and ref.clip_id not in known:
            raise ValueError(f"{src}: {where} clip_id: no clip {ref.clip_id!r} in the pool")
    return plan


def style_refs(config: StudyConfig) -> list[tuple[str, StyleRef]]:
    """Every leaf style reference of the study (``(table name, ref)``), interpolations expanded."""
    out: list[tuple[str, StyleRef]] = []

    def walk(where: str, ref: StyleRef) -> None:
        if ref.kind == "interpolate":
            walk(f"{where[:-1]}.interpolate.a]", ref.a)
            walk(f"{where[:-1]}.interpolate.b]", ref.b)
        else:
            out.append((where, ref))

    walk("[style]", config.style)
    for i, exp in enumerate(config.experiments):
        if exp.style is not None:
            walk(f"[experiments[{i}].style]", exp.style)
    return out


def experiment_clips(config: StudyConfig, exp: ExperimentConfig, plan: ClipPlan) -> tuple[str, ...]:
    """The clip ids of one experiment (its own list, or all main clips)."""
    return exp.clips if exp.clips is not None else tuple(c.id for c in plan.main)
