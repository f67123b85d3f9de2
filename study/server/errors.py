"""The one error type the participant routes raise; rendered as JSON (API) or a page (browser)."""

from __future__ import annotations


class StudyError(Exception):
    """A refused request: ``code`` is stable (docs/participant_api.md), ``message`` is for people."""

    def __init__(self, code: str, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.status = status

    def to_json(self) -> dict:
        return {"ok": False, "error": self.code, "message": self.message}
