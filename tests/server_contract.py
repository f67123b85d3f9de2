"""The participant API's contract (``docs/openapi.yaml``) as a checker for test responses.

:class:`ContractClient` is the Flask test client of the ``app`` fixture (``server_fixtures.py``):
every response under ``/api/`` that any server test receives is checked against the description
(documented status code, JSON content type, body schema); a mismatch fails the test there.
"""

from __future__ import annotations

import functools
import re
from typing import Any

import jsonschema_rs
from flask.testing import FlaskClient

from study.server.openapi import load_spec


@functools.lru_cache(maxsize=1)
def contract() -> Contract:
    """The contract of ``docs/openapi.yaml`` (read once per test session; immutable)."""
    return Contract(load_spec())


class Contract:
    """Response checks from an OpenAPI 3.1 document (local ``$ref``\\ s only)."""

    def __init__(self, spec: dict[str, Any]) -> None:
        self.spec = spec
        self.routes = [(re.compile("^" + "/".join("[^/]+" if p.startswith("{") else re.escape(p)
                                                  for p in path.split("/")) + "$"), path)
                       for path in spec["paths"]]
        self._validators: dict[str, Any] = {}

    def _validator(self, schema_ref: str):  # noqa: ANN202 - a jsonschema_rs validator
        if schema_ref not in self._validators:
            root = {"$ref": schema_ref, "components": self.spec["components"]}
            self._validators[schema_ref] = jsonschema_rs.Draft202012Validator(root)
        return self._validators[schema_ref]

    def _resolve(self, node: dict[str, Any]) -> dict[str, Any]:
        while "$ref" in node:
            node = functools.reduce(lambda d, k: d[k], node["$ref"].lstrip("#/").split("/"), self.spec)
        return node

    def operation(self, method: str, path: str) -> dict[str, Any] | None:
        """The operation of ``method path``; ``None`` for an undocumented path."""
        for regex, template in self.routes:
            if regex.match(path):
                op = self.spec["paths"][template].get(method.lower())
                if op is None:
                    raise AssertionError(f"{method} {path}: the method is not in docs/openapi.yaml")
                return op
        return None

    def check(self, method: str, path: str, status: int, content_type: str, body: Any) -> None:
        """Raise ``AssertionError`` (one line) unless the response is the documented one."""
        op = self.operation(method, path)
        if op is None:  # an undocumented path: only a refusal, in the documented shape
            responses = {str(status): {"content": {"application/json": {
                "schema": {"$ref": "#/components/schemas/Error"}}}}} if status >= 400 else {}
        else:
            responses = op["responses"]
        if str(status) not in responses:
            raise AssertionError(f"{method} {path}: status {status} is not documented "
                                 f"({', '.join(responses)}): {body!r:.200}")
        media = self._resolve(responses[str(status)]).get("content", {}).get("application/json")
        if media is None:
            return
        if not content_type.startswith("application/json"):
            raise AssertionError(f"{method} {path}: {status} is {content_type!r}, documented JSON")
        schema = media["schema"]
        ref = schema["$ref"] if "$ref" in schema else None
        validator = self._validator(ref) if ref else jsonschema_rs.Draft202012Validator(schema)
        errors = [f"{e.message} at {'/'.join(map(str, e.instance_path)) or '(root)'}"
                  for e in validator.iter_errors(body)]
        if errors:
            raise AssertionError(f"{method} {path}: {status} body breaks docs/openapi.yaml: "
                                 f"{'; '.join(errors[:3])}")


class ContractClient(FlaskClient):
    """A Flask test client that checks every ``/api/`` response against the contract;
    ``checked`` counts the responses checked by this client."""

    checked = 0

    def open(self, *args: Any, **kwargs: Any):  # noqa: ANN201 - werkzeug TestResponse
        resp = super().open(*args, **kwargs)
        req = resp.request
        if req.path.startswith("/api/"):
            body = resp.get_json(silent=True) if resp.is_json else None
            contract().check(req.method, req.path, resp.status_code, resp.content_type or "", body)
            self.checked += 1
        return resp
