"""The HIT server: a Flask app serving a built study package to crowd workers.

``create_app`` is the app factory (``gunicorn 'study.server:create_app()'``); nothing is built at
import time. This package never imports torch or pyrender.
"""

from __future__ import annotations

from typing import Any


def create_app(test_config: dict[str, Any] | None = None):  # noqa: ANN201 - flask.Flask
    """Build the app (see :func:`study.server.app.create_app`)."""
    from .app import create_app as _create_app

    return _create_app(test_config)


__all__ = ["create_app"]
