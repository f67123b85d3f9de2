"""The participant API's OpenAPI 3.1 description (``docs/openapi.yaml``), served at
``/api/openapi.json``.

The file ships inside the package (``study/server/openapi.yaml``, so a wheel serves it too);
``docs/openapi.yaml`` is a link to it.

The file is YAML in its JSON-compatible style, so it is read with the standard library; the
tests validate every API response against it and fuzz the API from it.
"""

from __future__ import annotations

import json
from pathlib import Path

from flask import Blueprint, current_app, jsonify

from .errors import StudyError

bp = Blueprint("openapi", __name__, url_prefix="/api")
SPEC_PATH = Path(__file__).resolve().with_name("openapi.yaml")


def load_spec(path: Path = SPEC_PATH) -> dict:
    """The description as a dict; raises ``FileNotFoundError`` naming the path."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: the OpenAPI description is missing (a broken install: reinstall the package)")
    return json.loads(path.read_text(encoding="utf-8"))


@bp.get("/openapi.json")
def spec():  # noqa: ANN201 - Flask response
    cached = current_app.extensions.get("b2f_openapi")
    if cached is None:
        try:
            cached = current_app.extensions["b2f_openapi"] = load_spec()
        except FileNotFoundError as exc:
            raise StudyError("not_found", str(exc), 404) from None
    return jsonify(cached)
