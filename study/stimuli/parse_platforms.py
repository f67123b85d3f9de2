"""``[platforms]``, ``[platforms.prolific]`` and ``[platforms.mturk]`` of the study file, as the
typed settings of ``study.manifest.platform_settings``."""

from __future__ import annotations

import re

from study.manifest.fields import Table
from study.manifest.platform_settings import (
    MturkQualifications,
    MturkSettings,
    PlatformSettings,
    ProlificSettings,
)


def parse_prolific(p: Table) -> ProlificSettings:
    """``[platforms.prolific]``: both completion codes, an optional completion URL with ``{code}``."""
    completion = p.get("completion_code", str)
    failed = p.get("failed_check_code", str)
    url = p.get("completion_url", str, default=None)
    if url is not None and "{code}" not in url:
        raise p.error("must contain {code}", "completion_url")
    texts = {k: p.get(k, str, default=None) for k in ("problem_code", "name", "description")}
    numbers = {k: p.get(k, int, default=None) for k in ("places", "reward_cents", "minutes")}
    for key, value in numbers.items():
        if value is not None and value < 1:
            raise p.error(f"must be >= 1, got {value}", key)
    codes = [c for c in (completion, failed, texts["problem_code"]) if c]
    if len(set(codes)) != len(codes):
        raise p.error("completion_code, failed_check_code and problem_code must differ", "problem_code")
    filters = p.get("filters", list, default=None)
    if filters is not None:
        for i, f in enumerate(filters):
            if (not isinstance(f, dict) or not isinstance(f.get("filter_id"), str)
                    or not ({"selected_values", "selected_range"} & set(f))):
                raise p.error(f"filters[{i}]: expected {{filter_id = \"...\", selected_values = [...]}} "
                              "or {filter_id = \"...\", selected_range = {lower = ..., upper = ...}}", "filters")
        filters = [dict(f) for f in filters]
    blocked = p.get("block_studies", list, default=None)
    if blocked is not None and not all(isinstance(s, str) and s for s in blocked):
        raise p.error("expected a list of Prolific study ids", "block_studies")
    p.done()
    return ProlificSettings(completion_code=completion, failed_check_code=failed, completion_url=url, **texts,
                            **numbers, filters=filters, block_studies=blocked)


def parse_qualifications(q: Table | None) -> MturkQualifications:
    """``[platforms.mturk.qualifications]``: approval rate (percent), approved HITs, country codes."""
    if q is None:
        return MturkQualifications()
    rate = q.get("approval_rate", int, default=None)
    if rate is not None and not 0 <= rate <= 100:
        raise q.error(f"must be a percentage 0-100, got {rate}", "approval_rate")
    approved = q.get("number_approved", int, default=None)
    if approved is not None and approved < 0:
        raise q.error(f"must be >= 0, got {approved}", "number_approved")
    locale = q.get("locale", (str, list), default=None)
    if isinstance(locale, list) and not all(isinstance(c, str) and len(c) == 2 for c in locale):
        raise q.error("expected two-letter country codes", "locale")
    q.done()
    return MturkQualifications(approval_rate=rate, number_approved=approved, locale=locale)


def parse_mturk(m: Table) -> MturkSettings:
    """``[platforms.mturk]``: the reward (required) and every optional HIT setting."""
    reward = m.get("reward", str)
    if not re.fullmatch(r"\d+\.\d\d", reward):
        raise m.error(f"expected dollars as a string like \"1.50\", got {reward!r}", "reward")
    quals = parse_qualifications(m.sub("qualifications"))
    texts = {k: m.get(k, str, default=None) for k in ("title", "description", "keywords")}
    numbers = {k: m.get(k, int, default=None)
               for k in ("assignments", "duration_minutes", "lifetime_hours", "auto_approval_hours")}
    for key, value in numbers.items():
        if value is not None and value < 1:
            raise m.error(f"must be >= 1, got {value}", key)
    m.done()
    return MturkSettings(reward=reward, **texts, **numbers, qualifications=quals)


def parse_platforms(t: Table | None) -> PlatformSettings:
    """``[platforms]``: the ``prolific`` and ``mturk`` tables (each optional)."""
    if t is None:
        return PlatformSettings()
    p, m = t.sub("prolific"), t.sub("mturk")
    settings = PlatformSettings(prolific=parse_prolific(p) if p is not None else None,
                                mturk=parse_mturk(m) if m is not None else None)
    t.done()
    return settings
