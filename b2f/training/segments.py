"""Training segmentation as in the authors' code (OFFICIAL_B2F.md §5-§6).

Clips are cut into 180-frame windows starting every 60 frames (the code's constant named
"overlap" is the hop, so consecutive windows share 120 frames; the paper's "60-frame overlap"
would be a hop of 120). We follow the code. Unlike the code's strict ``N > 180`` filter, a clip
of exactly 180 frames is kept (one window): the strict test is a defect.
"""

from __future__ import annotations

import numpy as np

SEGMENT_LEN = 180
HOP = 60
CROP_MIN = 60
CROP_MAX = 90


def segment_starts(n_frames: int, length: int = SEGMENT_LEN, hop: int = HOP) -> list[int]:
    """Start frames of the windows ``[s, s + length)`` with ``s + length <= n_frames``.

    ``floor((n_frames - length) / hop) + 1`` windows, none if the clip is shorter than ``length``.
    """
    if length <= 0 or hop <= 0:
        raise ValueError(f"segment length and hop must be positive, got {length}, {hop}")
    if n_frames < length:
        return []
    return list(range(0, n_frames - length + 1, hop))


def random_crop_bounds(
    rng: np.random.Generator,
    segment_len: int = SEGMENT_LEN,
    t_min: int = CROP_MIN,
    t_max: int = CROP_MAX,
) -> tuple[int, int]:
    """One random crop ``(start, length)`` inside a segment: length ~ U{t_min..t_max},
    start ~ U{0..segment_len - length} (the code draws one length per batch)."""
    if not 0 < t_min <= t_max <= segment_len:
        raise ValueError(f"crop lengths must satisfy 0 < {t_min} <= {t_max} <= {segment_len}")
    length = int(rng.integers(t_min, t_max + 1))
    start = int(rng.integers(0, segment_len - length + 1))
    return start, length
