"""``[style]`` and an experiment's ``[experiments.style]``: which face a study's style comes from
(a clip, a pool clip id, a shipped reference by name, an embedding file, or an interpolation of
two such references)."""

from __future__ import annotations

from b2f.inference.style_references import STYLE_REFERENCES, style_reference_path
from study.manifest.fields import Table
from study.stimuli.config import StyleRef
from study.stimuli.toml_values import ident, resolve_path


def parse_style(table: Table) -> StyleRef:
    kinds = [k for k in ("clip", "clip_id", "reference", "embedding", "interpolate") if table.has(k)]
    if len(kinds) != 1:
        raise table.error("give exactly one of clip = PATH, clip_id = ID, reference = NAME, embedding = PATH or "
                          f"[{table.name}.interpolate] (got {kinds or 'none'})")
    kind = kinds[0]
    if kind == "interpolate":
        t = table.sub("interpolate", required=True)
        a, b = parse_style(t.sub("a", required=True)), parse_style(t.sub("b", required=True))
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
        ref = StyleRef("clip", clip_id=ident(table, "clip_id", table.get("clip_id", str)), frames=frames)
    elif kind == "reference":  # a shipped style reference (b2f.inference.style_references)
        name = table.get("reference", str)
        if name not in STYLE_REFERENCES:
            raise table.error(f"unknown reference {name!r}; shipped: {', '.join(STYLE_REFERENCES)}", "reference")
        ref = StyleRef("clip", path=style_reference_path(name), frames=frames)
    else:
        ref = StyleRef(kind, path=resolve_path(table, kind, table.get(kind, str)), frames=frames)
    table.done()
    return ref
