"""ARKit blendshape names in the converter's output order.

The authors' FLAME->ARKit converter outputs 51 weights (no ``tongueOut``) in alphabetical
order; Live Link Face and most rigs use 52 (with ``tongueOut``). ``ARKIT_NAMES`` is the 51-name
converter order used everywhere in this toolkit; ``ARKIT_NAMES_52`` appends ``tongueOut``.
"""

from __future__ import annotations

from contracts.arkit import ARKIT_DIM, LIVE_LINK_DIM

ARKIT_NAMES: tuple[str, ...] = (
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "eyeBlinkLeft", "eyeBlinkRight",
    "eyeLookDownLeft", "eyeLookDownRight", "eyeLookInLeft", "eyeLookInRight", "eyeLookOutLeft",
    "eyeLookOutRight", "eyeLookUpLeft", "eyeLookUpRight", "eyeSquintLeft", "eyeSquintRight",
    "eyeWideLeft", "eyeWideRight", "jawForward", "jawLeft", "jawOpen", "jawRight", "mouthClose",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthFrownLeft", "mouthFrownRight", "mouthFunnel",
    "mouthLeft", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPressLeft", "mouthPressRight",
    "mouthPucker", "mouthRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower",
    "mouthShrugUpper", "mouthSmileLeft", "mouthSmileRight", "mouthStretchLeft",
    "mouthStretchRight", "mouthUpperUpLeft", "mouthUpperUpRight", "noseSneerLeft",
    "noseSneerRight",
)  # fmt: skip

ARKIT_NAMES_52: tuple[str, ...] = ARKIT_NAMES + ("tongueOut",)

assert len(ARKIT_NAMES) == ARKIT_DIM and len(ARKIT_NAMES_52) == LIVE_LINK_DIM
N_ARKIT = ARKIT_DIM
ARKIT_INDEX: dict[str, int] = {name: i for i, name in enumerate(ARKIT_NAMES)}
