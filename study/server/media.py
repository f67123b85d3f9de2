"""Videos and posters of the package, with HTTP Range (206), ETags and long cache lifetimes.

Only files the manifest lists are served (their names are content hashes, so caching them
"immutable" is safe, and a URL says nothing about the condition)."""

from __future__ import annotations

from flask import Blueprint, abort, current_app, send_from_directory

from . import context

bp = Blueprint("media", __name__, url_prefix="/media")


def _listed() -> set[str]:
    cache = current_app.extensions.get("b2f_media")
    if cache is None:
        pkg = context.package()
        cache = {s.file for s in [*pkg.stimuli.values(), pkg.practice]}
        cache |= {s.poster for s in [*pkg.stimuli.values(), pkg.practice] if s.poster}
        current_app.extensions["b2f_media"] = cache
    return cache


@bp.get("/<kind>/<name>")
def media(kind: str, name: str):  # noqa: ANN201
    rel = f"{kind}/{name}"
    if rel not in _listed():
        abort(404)
    max_age = int(current_app.config["VIDEO_MAX_AGE_S"])
    resp = send_from_directory(context.package().root / kind, name, conditional=True, max_age=max_age)
    resp.headers["Cache-Control"] = f"public, max-age={max_age}, immutable"
    return resp
