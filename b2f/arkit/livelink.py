"""The Live Link Face CSV layout (Epic's iOS app; read by Unreal's Live Link Face importer,
Blender/Maya add-ons and most ARKit tools).

One row per frame::

    Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,...,TongueOut,HeadYaw,HeadPitch,
    HeadRoll,LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll
    00:00:00:00.000,61,0.012300,0.000000,...

* the 52 ARKit shapes in Apple's ``ARFaceAnchor`` order (left eye, right eye, jaw, mouth, brows,
  cheeks, nose, tongue) with PascalCase names, then 9 head/eye rotations (written as 0 here:
  B2F animates no head or eye rotation; the body carries the head);
* ``BlendShapeCount`` = 61 (the 52 shapes + the 9 rotations), as the app writes it;
* ``Timecode`` = ``HH:MM:SS:FF.fff`` with ``FF`` the frame within the second at the timecode
  rate and ``.fff`` the sub-frame fraction (the app's ``FQualifiedFrameTime`` sub-frame, in
  thousandths of a frame). Our frames lie exactly on the 30 fps grid, so it is always ``.000``.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence

import numpy as np

from b2f.arkit.names import ARKIT_NAMES_52

#: the 52 shapes in Live Link Face column order (camelCase ARKit names)
LIVELINK_ORDER: tuple[str, ...] = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight",
    "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight", "jawForward",
    "jawRight", "jawLeft", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthRight",
    "mouthLeft", "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft",
    "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft",
    "browOuterUpRight", "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft",
    "noseSneerRight", "tongueOut",
)  # fmt: skip
ROTATION_COLUMNS: tuple[str, ...] = (
    "HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
    "RightEyeYaw", "RightEyePitch", "RightEyeRoll",
)  # fmt: skip
BLENDSHAPE_COUNT = len(LIVELINK_ORDER) + len(ROTATION_COLUMNS)  # 61


def pascal(name: str) -> str:
    """ARKit camelCase -> Live Link Face PascalCase (``eyeBlinkLeft`` -> ``EyeBlinkLeft``)."""
    return name[:1].upper() + name[1:]


def livelink_columns() -> list[str]:
    """The 63 CSV columns in order."""
    return ["Timecode", "BlendShapeCount", *(pascal(n) for n in LIVELINK_ORDER), *ROTATION_COLUMNS]


def timecode(frame: int, fps: int = 30, subframe: float = 0.0) -> str:
    """Frame index -> ``HH:MM:SS:FF.fff`` (non-drop-frame; ``subframe`` in [0, 1))."""
    if frame < 0 or fps < 1:
        raise ValueError(f"timecode needs frame >= 0 and fps >= 1, got {frame}, {fps}")
    seconds, ff = divmod(int(frame), int(fps))
    minutes, ss = divmod(seconds, 60)
    hh, mm = divmod(minutes, 60)
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}.{round(subframe * 1000):03d}"


def to_livelink_order(arkit52: np.ndarray) -> np.ndarray:
    """``(T, 52)`` in :data:`ARKIT_NAMES_52` order -> ``(T, 52)`` in Live Link Face order."""
    index = [ARKIT_NAMES_52.index(n) for n in LIVELINK_ORDER]
    return np.asarray(arkit52)[:, index]


def livelink_csv_text(arkit52: np.ndarray, fps: int = 30, rotations: Sequence[float] | None = None) -> str:
    """CSV text of ``arkit52 (T, 52)`` (:data:`ARKIT_NAMES_52` order, already clamped)."""
    arkit52 = np.asarray(arkit52, dtype=np.float64)
    if arkit52.ndim != 2 or arkit52.shape[1] != len(ARKIT_NAMES_52):
        raise ValueError(f"ARKit weights must be (T, 52), got {arkit52.shape}")
    ordered = to_livelink_order(arkit52)
    rot = ["0.000000"] * len(ROTATION_COLUMNS) if rotations is None else [f"{v:.6f}" for v in rotations]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(livelink_columns())
    for i, row in enumerate(ordered):
        writer.writerow([timecode(i, fps), BLENDSHAPE_COUNT, *(f"{v:.6f}" for v in row), *rot])
    return buf.getvalue()
