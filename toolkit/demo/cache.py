"""Reusing what is up to date: step stamps in ``DIR/demo_state.json``."""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from contracts.files import atomic_write_text

STATE_FILE = "demo_state.json"


class StepCache:
    """Stamps of finished steps: ``{step: sha256 of its inputs}`` in ``out/demo_state.json``."""

    def __init__(self, out: Path) -> None:
        self.path = out / STATE_FILE
        self.state: dict[str, str] = json.loads(self.path.read_text()) if self.path.is_file() else {}

    @staticmethod
    def stamp(*parts: Any) -> str:
        blob = json.dumps(parts, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()

    def fresh(self, step: str, stamp: str, *outputs: Path) -> bool:
        return self.state.get(step) == stamp and all(p.exists() for p in outputs)

    def done(self, step: str, stamp: str) -> None:
        self.state[step] = stamp
        atomic_write_text(self.path, json.dumps(self.state, indent=2))


def _timed(timings: dict[str, float], name: str, fn: Callable[[], Any]) -> Any:
    t0 = time.perf_counter()
    value = fn()
    timings[name] = round(time.perf_counter() - t0, 1)
    return value
