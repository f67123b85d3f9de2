"""Checks of an imported clip that catch a wrong retarget: where the head looks.

A retarget that gets a skeleton's bone axes wrong shows first in the head: on a clip where the actor
looks ahead (walking, running, waving) the imported head turns far from the pelvis's heading.
"""

from __future__ import annotations

import numpy as np

from b2f.motion.fk import clip_joints
from b2f.motion.motionx import MotionXClip
from b2f.motion.skeleton import default_skeleton

#: an imported clip whose median head yaw from the pelvis exceeds this is reported
HEAD_YAW_WARN_DEG = 75.0  # a wrong bone-axis mapping gave 95-117; a sideways walk, 50-66


def head_yaw_deg(clip: MotionXClip) -> np.ndarray:
    """Per frame, the yaw (degrees, + = to the actor's left) of the head's forward (+z) in the
    pelvis's frame, ``(T,)``."""
    sk = default_skeleton()
    rot = clip_joints(clip, sk).rotations.double().numpy()
    rel = np.einsum("nba,nbc->nac", rot[:, sk.index("pelvis")], rot[:, sk.index("head")])
    fwd = rel[:, :, 2]
    return np.degrees(np.arctan2(fwd[:, 0], fwd[:, 2]))


def median_head_yaw_deg(clip: MotionXClip) -> float:
    """Median over frames of ``|head yaw from the pelvis|`` (degrees)."""
    return float(np.median(np.abs(head_yaw_deg(clip))))
