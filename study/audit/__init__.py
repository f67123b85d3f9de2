"""The stimulus audit: model-free measures of what each pair of a built package shows
(``docs/audit.md``). ``audit_package(PKG)`` returns the tidy table; ``write_audit(PKG)`` writes
``PKG/audit/``; ``b2f study audit PKG`` is the command."""

from __future__ import annotations

from study.audit.audit import COLUMNS, audit_package, read_audit_summary, summary_line, write_audit

__all__ = ["COLUMNS", "audit_package", "read_audit_summary", "summary_line", "write_audit"]
