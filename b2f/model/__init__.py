"""The B2F network (``B2F``), its parts and output dataclasses."""

from b2f.model.network import B2F, B2FOutput
from b2f.model.style import StyleOutput

__all__ = ["B2F", "B2FOutput", "StyleOutput"]
