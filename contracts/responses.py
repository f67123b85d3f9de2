"""The response schema's fixed vocabulary: the contract between the study and the analysis.

``responses.csv`` (written by ``b2f study export``, read by ``b2f analyze``) has exactly
:data:`COLUMNS` in this order; ``docs/response_schema.md`` describes each one.
"""

from __future__ import annotations

#: the columns of ``responses.csv``, in this order
COLUMNS: tuple[str, ...] = (
    "study", "experiment", "participant", "platform", "worker_hash", "trial", "kind", "stimulus",
    "clip", "method_side", "baseline", "question", "response", "rt_ms", "plays", "completed",
    "answered_at", "timing_flag",
)
#: columns of COLUMNS added after the first release: a file without them is still read (the
#: column is then empty, i.e. "not judged")
LATER_COLUMNS: tuple[str, ...] = ("timing_flag",)
#: optional columns understood when present (others are kept and ignored)
OPTIONAL_COLUMNS: tuple[str, ...] = ("expected",)
#: the five-point A/B scale, from "A is much better" to "B is much better" (fixed values; the
#: study file sets only their labels)
SCALE_VALUES: tuple[str, ...] = ("strongly_a", "slightly_a", "no_difference", "slightly_b", "strongly_b")
#: the same scale re-mapped to the method's side (the analysis' categories)
CATEGORIES: tuple[str, ...] = (
    "strongly_method", "slightly_method", "no_difference", "slightly_baseline", "strongly_baseline",
)
#: trial kinds: main pairs, step-motion catches, instructed-response catches
KINDS: tuple[str, ...] = ("main", "catch", "instructed")
#: the two sides of a stimulus
SIDES: tuple[str, ...] = ("A", "B")
#: crowd platforms a participant can come from
PLATFORMS: tuple[str, ...] = ("mturk", "prolific", "local")
#: the paper's three questions (others are allowed)
PAPER_QUESTIONS: tuple[str, ...] = ("naturalness", "engagement", "expressiveness")
