"""Shared contracts of the toolkit, standard library only.

Every package imports these instead of retyping them: the response columns, the A/B scale, trial
kinds, sides and platforms (:mod:`contracts.responses`), the frame rate and the face vector's
layout (:mod:`contracts.face`), the ARKit weights' width (:mod:`contracts.arkit`), the command
tables' format (:mod:`contracts.commands`), and the atomic-write / content-hash helpers
(:mod:`contracts.files`). Nothing here imports numpy, torch or any other package of the toolkit,
so the HIT server and the analysis can use it without pulling in the model.
"""

from contracts.arkit import ARKIT_DIM
from contracts.face import EXPR_DIM, FACE_DIM, FPS, JAW_DIM, expression_of, jaw_of
from contracts.files import atomic_open, atomic_write_bytes, atomic_write_text, sha256_file
from contracts.responses import (
    CATEGORIES,
    COLUMNS,
    KINDS,
    OPTIONAL_COLUMNS,
    PAPER_QUESTIONS,
    PLATFORMS,
    SCALE_VALUES,
    SIDES,
)

__all__ = [
    "ARKIT_DIM", "CATEGORIES", "COLUMNS", "EXPR_DIM", "FACE_DIM", "FPS", "JAW_DIM", "KINDS", "OPTIONAL_COLUMNS",
    "PAPER_QUESTIONS", "PLATFORMS", "SCALE_VALUES", "SIDES", "atomic_open", "atomic_write_bytes",
    "atomic_write_text", "expression_of", "jaw_of", "sha256_file",
]  # fmt: skip
