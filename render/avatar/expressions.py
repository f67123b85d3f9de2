"""Six reference expressions as ARKit weights (the contact sheet and the rig's tests).

The weights follow FACS-style descriptions of the prototypical expressions (happy: AU6+12;
sad: AU1+4+15; angry: AU4+5/7+23/24; surprised: AU1+2+5+26; strained: AU4+6/7+9+20+25),
mapped onto ARKit names.
"""

from __future__ import annotations

import numpy as np

from b2f.arkit.names import ARKIT_INDEX, N_ARKIT


def _lr(stem: str, value: float) -> dict[str, float]:
    return {stem + "Left": value, stem + "Right": value}


EXPRESSIONS: dict[str, dict[str, float]] = {
    "neutral": {},
    "happy": {
        **_lr("mouthSmile", 1.0), **_lr("cheekSquint", 0.7), **_lr("eyeSquint", 0.35),
        "jawOpen": 0.16, **_lr("mouthUpperUp", 0.35), **_lr("mouthLowerDown", 0.25),
        **_lr("browOuterUp", 0.2),
    },
    "sad": {
        "browInnerUp": 1.0, **_lr("mouthFrown", 1.0), "mouthShrugLower": 0.6,
        **_lr("eyeBlink", 0.3), **_lr("eyeLookDown", 0.45), **_lr("mouthPress", 0.3),
        **_lr("browDown", 0.15),
    },
    "angry": {
        **_lr("browDown", 1.0), **_lr("noseSneer", 0.7), **_lr("eyeSquint", 0.35),
        **_lr("eyeWide", 0.3), **_lr("mouthFrown", 0.6), **_lr("mouthPress", 0.7),
        "mouthRollLower": 0.25, "jawForward": 0.2,
    },
    "surprised": {
        "browInnerUp": 1.0, **_lr("browOuterUp", 1.0), **_lr("eyeWide", 1.0),
        "jawOpen": 0.75, "mouthFunnel": 0.35,
    },
    "strained": {
        **_lr("browDown", 0.8), "browInnerUp": 0.5, **_lr("eyeSquint", 0.9), **_lr("eyeBlink", 0.45),
        **_lr("cheekSquint", 0.8), **_lr("noseSneer", 0.7), **_lr("mouthStretch", 1.0),
        **_lr("mouthUpperUp", 0.7), **_lr("mouthLowerDown", 0.6), "jawOpen": 0.05,
    },
}  # fmt: skip


def expression_weights(name: str) -> np.ndarray:
    """``(51,)`` float32 ARKit weights of a reference expression; ``ValueError`` if unknown."""
    if name not in EXPRESSIONS:
        raise ValueError(f"unknown expression {name!r}; choose from {', '.join(EXPRESSIONS)}")
    w = np.zeros(N_ARKIT, dtype=np.float32)
    for key, value in EXPRESSIONS[name].items():
        w[ARKIT_INDEX[key]] = value
    return w
