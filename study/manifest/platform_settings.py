"""The ``[platforms.prolific]`` / ``[platforms.mturk]`` tables as typed settings.

The study file's parser (``study.stimuli.parse_platforms``) builds them; the manifest stores them as
``study.platforms`` (:meth:`PlatformSettings.to_manifest`, unset keys omitted) and the platform
commands read them back from a package with :meth:`PlatformSettings.from_manifest`. Standard
library only, so the HIT server can use it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from study.manifest.fields import Fields
from study.manifest.model import MANIFEST_NAME


def _fields_of(cls: type, data: Mapping[str, Any], where: str, source: str = MANIFEST_NAME) -> dict[str, Any]:
    """``data`` when it has only ``cls``'s fields (the manifest reader's ``Fields`` rejects the rest)."""
    table = Fields(data, where, source)
    table.seen = {f.name for f in fields(cls)}
    table.done()
    return dict(table.data)


def _set_only(pairs: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in pairs.items() if v is not None}


@dataclass(frozen=True)
class ProlificSettings:
    """Completion codes (completed study / failed attention check / ended after problem reports)
    and an optional completion URL (containing ``{code}``); the rest is what
    ``b2f study prolific create`` sends (``None`` = the command's default). The study file requires
    the first two codes; a hand-written manifest may lack them, which ``b2f study prolific`` reports."""

    completion_code: str | None = None
    failed_check_code: str | None = None
    completion_url: str | None = None
    problem_code: str | None = None
    name: str | None = None
    description: str | None = None
    places: int | None = None
    reward_cents: int | None = None
    minutes: int | None = None
    #: Prolific eligibility filters, sent as given: ``[{"filter_id": ..., "selected_values": [...]}]``
    filters: list[dict[str, Any]] | None = None
    #: Prolific study ids whose participants may not take part (a ``previous_studies`` block)
    block_studies: list[str] | None = None

    def to_manifest(self) -> dict[str, Any]:
        return _set_only({f.name: getattr(self, f.name) for f in fields(self)})


@dataclass(frozen=True)
class MturkQualifications:
    """Worker requirements: minimum percent approved, minimum approved HITs, country code(s)."""

    approval_rate: int | None = None
    number_approved: int | None = None
    locale: str | list[str] | None = None

    def to_manifest(self) -> dict[str, Any]:
        return _set_only({"approval_rate": self.approval_rate, "number_approved": self.number_approved,
                          "locale": self.locale})


@dataclass(frozen=True)
class MturkSettings:
    """Every documented ``[platforms.mturk]`` key (``None`` = not set: the command's default)."""

    reward: str
    title: str | None = None
    description: str | None = None
    keywords: str | None = None
    assignments: int | None = None
    duration_minutes: int | None = None
    lifetime_hours: int | None = None
    auto_approval_hours: int | None = None
    qualifications: MturkQualifications = field(default_factory=MturkQualifications)

    def to_manifest(self) -> dict[str, Any]:
        plain = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "qualifications"}
        return _set_only(plain) | {"qualifications": self.qualifications.to_manifest()}

    @classmethod
    def from_manifest(cls, data: Mapping[str, Any], where: str = "study.platforms.mturk") -> MturkSettings:
        values = _fields_of(cls, data, where)
        quals = _fields_of(MturkQualifications, values.pop("qualifications", None) or {},
                           f"{where}.qualifications")
        return cls(**values, qualifications=MturkQualifications(**quals))


@dataclass(frozen=True)
class PlatformSettings:
    """The configured platforms (``None`` = that platform's table is absent)."""

    prolific: ProlificSettings | None = None
    mturk: MturkSettings | None = None

    def to_manifest(self) -> dict[str, dict[str, Any]]:
        """The manifest's ``study.platforms``: only the configured platforms."""
        out: dict[str, dict[str, Any]] = {}
        if self.prolific is not None:
            out["prolific"] = self.prolific.to_manifest()
        if self.mturk is not None:
            out["mturk"] = self.mturk.to_manifest()
        return out

    @classmethod
    def from_manifest(cls, data: Mapping[str, Any], where: str = "study.platforms") -> PlatformSettings:
        """Read a manifest's ``study.platforms``; raises ``ValueError`` naming an unknown key."""
        _fields_of(cls, data, where)
        prolific = data.get("prolific")
        mturk = data.get("mturk")
        return cls(
            prolific=ProlificSettings(**_fields_of(ProlificSettings, prolific, f"{where}.prolific"))
            if prolific is not None else None,
            mturk=MturkSettings.from_manifest(mturk, f"{where}.mturk") if mturk is not None else None,
        )
