"""The body clips of the study file: ``[clips]`` (the pool, trimming, ``[clips.import]``) and the
clips of ``[catch]``, ``[instructed]`` and ``[practice]``."""

from __future__ import annotations

from contracts.responses import SCALE_VALUES
from study.manifest.fields import Table
from study.stimuli.config import (
    IMPORT_SKELETONS,
    IMPORT_UNITS,
    IMPORT_UP,
    CatchConfig,
    ClipImport,
    ClipRef,
    ClipsConfig,
    InstructedConfig,
    PracticeConfig,
)
from study.stimuli.toml_values import clip_list, count_or_paths, ident, resolve_path


def parse_clips(t: Table) -> ClipsConfig:
    sources = [k for k in ("paths", "directory", "synthetic") if t.has(k)]
    if len(sources) != 1:
        raise t.error(f"give exactly one of paths = [...], directory = PATH or synthetic = {{...}} "
                      f"(got {sources or 'none'})")
    pool: tuple[ClipRef, ...] = ()
    directory = None
    syn_n, syn_seed, syn_dur = None, 0, 10.0
    if sources[0] == "paths":
        pool = clip_list(t, "paths")
    elif sources[0] == "directory":
        directory = resolve_path(t, "directory", t.get("directory", str))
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
    imp = parse_clip_import(t.sub("import"))
    t.done()
    return ClipsConfig(pool=pool, directory=directory, synthetic_clips=syn_n, synthetic_seed=syn_seed,
                       synthetic_duration_s=syn_dur, main=main, select=select, duration_s=duration, offset_s=offset,
                       import_options=imp)


def parse_clip_import(t: Table | None) -> ClipImport:
    """``[clips.import]``: skeleton (a name or a mapping TOML path), units, up (docs/import.md)."""
    if t is None:
        return ClipImport()
    skeleton = t.get("skeleton", str, default="auto")
    if skeleton.lower().endswith(".toml"):
        path = resolve_path(t, "skeleton", skeleton)
        if not path.is_file():
            raise t.error(f"mapping TOML {path} not found", "skeleton")
        skeleton = str(path)
    elif skeleton not in IMPORT_SKELETONS:
        raise t.error(f"expected one of {', '.join(IMPORT_SKELETONS)} or a mapping .toml, got {skeleton!r}",
                      "skeleton")
    values = {}
    for key, allowed in (("units", IMPORT_UNITS), ("up", IMPORT_UP)):
        values[key] = t.get(key, str, default="auto")
        if values[key] not in allowed:
            raise t.error(f"expected one of {', '.join(allowed)}, got {values[key]!r}", key)
    t.done()
    return ClipImport(skeleton=skeleton, **values)


def parse_catch(ct: Table | None) -> CatchConfig:
    """``[catch]``: step catches (a count of pool clips or explicit paths) and the hold length."""
    if ct is None:
        return CatchConfig()
    count, paths = count_or_paths(ct, "clips", 2)
    hold = ct.get("hold_frames", int, default=30)
    if hold < 1:
        raise ct.error(f"must be >= 1, got {hold}", "hold_frames")
    end_after = ct.get("end_after_failures", int, default=None)
    if end_after is not None and end_after < 1:
        raise ct.error(f"must be >= 1, got {end_after}", "end_after_failures")
    ct.done()
    return CatchConfig(count=count, paths=paths, hold_frames=hold, end_after_failures=end_after)


def parse_instructed(it: Table | None) -> InstructedConfig:
    """``[instructed]``: instructed-response catches (answer, text, baseline)."""
    if it is None:
        return InstructedConfig()
    count, paths = count_or_paths(it, "clips", 1)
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
    return instructed


def parse_practice(pt: Table | None) -> PracticeConfig:
    """``[practice]``: the practice clip (default: the next pool clip) and its baseline."""
    if pt is None:
        return PracticeConfig()
    clip = pt.get("clip", str, default=None)
    ref = None
    if clip is not None:
        cpath = resolve_path(pt, "clip", clip)
        ref = ClipRef(ident(pt, "clip", cpath.stem), cpath)
    baseline = pt.get("baseline", str, default="static")
    if baseline not in ("static", "step"):
        raise pt.error(f"expected \"static\" or \"step\", got {baseline!r}", "baseline")
    pt.done()
    return PracticeConfig(path=ref, baseline=baseline)
