"""Prolific without its API: the study URL to paste into Prolific and the completion codes
(``b2f study prolific DIR --url BASE``, ``study.platforms.cli``; the API commands:
``study.platforms.prolific_api``).

Prolific replaces the ``{{%PROLIFIC_PID%}}``, ``{{%STUDY_ID%}}`` and ``{{%SESSION_ID%}}``
placeholders; the server refuses a link where they were left unfilled. At the end the server
redirects to Prolific's completion URL with the package's ``completion_code`` (or
``failed_check_code`` for a failed attention check).
"""

from __future__ import annotations

from pathlib import Path

from study.manifest.platform_settings import PlatformSettings, ProlificSettings
from study.server.served_study import load_package

PLACEHOLDERS = "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"


def study_url(base_url: str) -> str:
    """The URL to paste into Prolific's "study URL" field."""
    if not base_url.startswith(("https://", "http://")):
        raise ValueError(f"base URL {base_url!r} must start with https://")
    return f"{base_url.rstrip('/')}/?{PLACEHOLDERS}"


def codes(package_dir: str | Path) -> dict[str, str]:
    """``{"completion_code": ..., "failed_check_code": ...}`` from the package."""
    package = load_package(package_dir)
    prolific = PlatformSettings.from_manifest(package.platforms).prolific or ProlificSettings()
    found = {"completion_code": prolific.completion_code, "failed_check_code": prolific.failed_check_code}
    missing = [k for k, v in found.items() if not v]
    if missing:
        raise ValueError(f"{package.root / 'manifest.json'}: study.platforms.prolific lacks {', '.join(missing)}")
    return {k: str(v) for k, v in found.items()}
