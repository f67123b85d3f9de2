"""Facial motion of the synthetic world, authored in ARKit weights ``(T, 51)``.

face = clip_[0,1]( persona style + body-caused reactions + blinks + noise )

* **Reactions** (content, caused by the body, persona-independent): each cause signal from
  :mod:`b2f.synth.body` is delayed by a lag and shaped by an attack/decay response, then drives a
  set of ARKit channels (:data:`RULES`).
* **Style** (persona, action-independent): constant per-clip offsets of the persona's channels
  (:data:`PERSONAS`) times an intensity, with left/right asymmetry and a slow drift.

Everything is documented in ``docs/synthetic_world.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2f.arkit.names import ARKIT_INDEX, N_ARKIT
from b2f.synth.body import IMPULSE_CAUSES
from contracts.face import FPS


@dataclass(frozen=True)
class Rule:
    """One body -> face rule: ``cause`` drives ``channels`` (name -> gain) after ``lag_s``,
    rising with time constant ``attack_s`` and falling with ``decay_s``."""

    cause: str
    channels: dict[str, float]
    lag_s: float
    attack_s: float
    decay_s: float


RULES: tuple[Rule, ...] = (
    # exertion (lift, squat, crouch rise, jump take-off, running) -> strain
    Rule("exertion", {"browDownLeft": 0.8, "browDownRight": 0.8, "eyeSquintLeft": 0.7,
                      "eyeSquintRight": 0.7, "mouthPressLeft": 0.8, "mouthPressRight": 0.8,
                      "noseSneerLeft": 0.3, "noseSneerRight": 0.3, "cheekSquintLeft": 0.3,
                      "cheekSquintRight": 0.3}, lag_s=0.15, attack_s=0.12, decay_s=0.45),
    # rapid head turn (onset) -> surprise
    Rule("headturn", {"browInnerUp": 0.9, "browOuterUpLeft": 0.8, "browOuterUpRight": 0.8,
                      "eyeWideLeft": 0.9, "eyeWideRight": 0.9, "jawOpen": 0.3},
         lag_s=0.12, attack_s=0.06, decay_s=0.6),
    # landing (touch-down) -> mouth open, exhale
    Rule("landing", {"jawOpen": 0.8, "mouthFunnel": 0.3, "eyeBlinkLeft": 0.4, "eyeBlinkRight": 0.4},
         lag_s=0.07, attack_s=0.04, decay_s=0.3),
    # waving -> smile
    Rule("wave", {"mouthSmileLeft": 0.8, "mouthSmileRight": 0.8, "cheekSquintLeft": 0.5,
                  "cheekSquintRight": 0.5, "eyeSquintLeft": 0.2, "eyeSquintRight": 0.2},
         lag_s=0.25, attack_s=0.3, decay_s=0.5),
    # dancing -> mild smile
    Rule("dance", {"mouthSmileLeft": 0.45, "mouthSmileRight": 0.45, "cheekSquintLeft": 0.25,
                   "cheekSquintRight": 0.25}, lag_s=0.3, attack_s=0.5, decay_s=0.6),
    # holding a stretch -> yawn
    Rule("stretch", {"jawOpen": 0.6, "eyeBlinkLeft": 0.6, "eyeBlinkRight": 0.6, "browInnerUp": 0.3,
                     "mouthStretchLeft": 0.3, "mouthStretchRight": 0.3},
         lag_s=0.35, attack_s=0.5, decay_s=0.5),
    # running -> mouth open for breathing
    Rule("run", {"jawOpen": 0.3, "mouthLowerDownLeft": 0.2, "mouthLowerDownRight": 0.2},
         lag_s=0.3, attack_s=0.4, decay_s=0.5),
    # arm gestures (pointing, beckoning, talking hands) -> brows rise, mouth opens a little
    Rule("gesture", {"browInnerUp": 0.35, "browOuterUpLeft": 0.45, "browOuterUpRight": 0.45,
                     "jawOpen": 0.15, "mouthStretchLeft": 0.1, "mouthStretchRight": 0.1},
         lag_s=0.1, attack_s=0.2, decay_s=0.4),
    # a bow or nod (the head pitching down fast) -> eyes close and look down
    Rule("nod", {"eyeBlinkLeft": 0.7, "eyeBlinkRight": 0.7, "eyeLookDownLeft": 0.4, "eyeLookDownRight": 0.4,
                 "browDownLeft": 0.2, "browDownRight": 0.2}, lag_s=0.05, attack_s=0.05, decay_s=0.35),
    # each footfall jolts the face: the jaw drops a little and springs back
    Rule("footfall", {"jawOpen": 0.25, "mouthLowerDownLeft": 0.12, "mouthLowerDownRight": 0.12,
                      "cheekSquintLeft": 0.08, "cheekSquintRight": 0.08},
         lag_s=0.03, attack_s=0.03, decay_s=0.15),
)  # fmt: skip

#: persona -> (Motion-X/official label word, ARKit channel offsets at intensity 1)
PERSONAS: dict[str, tuple[str, dict[str, float]]] = {
    "neutral": ("neutral", {}),
    "happy": ("happy", {"mouthSmileLeft": 0.55, "mouthSmileRight": 0.55, "cheekSquintLeft": 0.35,
                        "cheekSquintRight": 0.35, "eyeSquintLeft": 0.15, "eyeSquintRight": 0.15}),
    "sad": ("sad", {"browInnerUp": 0.55, "mouthFrownLeft": 0.5, "mouthFrownRight": 0.5,
                    "eyeLookDownLeft": 0.2, "eyeLookDownRight": 0.2, "mouthShrugLower": 0.25}),
    "angry": ("angry", {"browDownLeft": 0.6, "browDownRight": 0.6, "noseSneerLeft": 0.3,
                        "noseSneerRight": 0.3, "mouthPressLeft": 0.3, "mouthPressRight": 0.3,
                        "eyeSquintLeft": 0.25, "eyeSquintRight": 0.25, "jawForward": 0.15}),
    "surprised": ("surprise", {"eyeWideLeft": 0.5, "eyeWideRight": 0.5, "browInnerUp": 0.45,
                               "browOuterUpLeft": 0.5, "browOuterUpRight": 0.5, "jawOpen": 0.2}),
    "disgusted": ("disgust", {"noseSneerLeft": 0.6, "noseSneerRight": 0.6, "mouthUpperUpLeft": 0.45,
                              "mouthUpperUpRight": 0.45, "browDownLeft": 0.25, "browDownRight": 0.25,
                              "cheekSquintLeft": 0.25, "cheekSquintRight": 0.25}),
    "fearful": ("fear", {"eyeWideLeft": 0.45, "eyeWideRight": 0.45, "browInnerUp": 0.55,
                         "mouthStretchLeft": 0.45, "mouthStretchRight": 0.45,
                         "mouthFrownLeft": 0.2, "mouthFrownRight": 0.2}),
    "contemptuous": ("contempt", {"mouthSmileLeft": 0.45, "mouthDimpleLeft": 0.35,
                                  "eyeSquintLeft": 0.2, "mouthPressRight": 0.15,
                                  "browDownRight": 0.1}),
}  # fmt: skip
PERSONA_NAMES: tuple[str, ...] = tuple(PERSONAS)
INTENSITY_RANGE = (0.6, 1.3)
ASYMMETRY_RANGE = (-0.3, 0.3)
BLINK_RATE_HZ = 0.3
NOISE_STD = 0.015


def response_kernel(rule: Rule) -> np.ndarray:
    """Causal response of a rule, ``(K,)``: zero for ``lag`` frames, then
    ``(1 - exp(-tau / attack)) * exp(-tau / decay)``; peak 1 for impulse causes, unit sum for
    continuous causes (so a held cause of level c settles near c)."""
    lag = int(round(rule.lag_s * FPS))
    tau = np.arange(int(5 * (rule.attack_s + rule.decay_s) * FPS) + 2) / FPS
    k = (1.0 - np.exp(-tau / rule.attack_s)) * np.exp(-tau / rule.decay_s)
    k = k / (k.max() if rule.cause in IMPULSE_CAUSES else k.sum())
    return np.concatenate([np.zeros(lag), k])


def _response(signal: np.ndarray, rule: Rule) -> np.ndarray:
    """The rule's response to ``signal`` ``(T,)`` (causal convolution), ``(T,)``."""
    return np.convolve(signal, response_kernel(rule))[: signal.shape[0]]


def reaction_weights(causes: dict[str, np.ndarray]) -> np.ndarray:
    """Body-caused ARKit weights ``(T, 51)`` (before style and clipping)."""
    n = next(iter(causes.values())).shape[0]
    out = np.zeros((n, N_ARKIT))
    for rule in RULES:
        sig = causes.get(rule.cause)
        if sig is None or not np.any(sig):
            continue
        r = _response(np.asarray(sig, dtype=np.float64), rule)
        for ch, g in rule.channels.items():
            out[:, ARKIT_INDEX[ch]] += g * r
    return out


@dataclass(frozen=True)
class Persona:
    """A face style: ``name`` (key of :data:`PERSONAS`), ``intensity``, ``asymmetry`` (+ = left
    stronger)."""

    name: str
    intensity: float
    asymmetry: float

    @property
    def label(self) -> str:
        """The Motion-X / official emotion word of this persona."""
        return PERSONAS[self.name][0]


def draw_persona(rng: np.random.Generator, name: str | None = None) -> Persona:
    """Random persona (uniform over :data:`PERSONA_NAMES` unless ``name`` is given)."""
    if name is not None and name not in PERSONAS:
        raise ValueError(f"unknown persona {name!r}; choose from {', '.join(PERSONA_NAMES)}")
    drawn = str(rng.choice(PERSONA_NAMES))
    return Persona(
        name=name or drawn,
        intensity=float(rng.uniform(*INTENSITY_RANGE)),
        asymmetry=float(rng.uniform(*ASYMMETRY_RANGE)),
    )


def style_weights(persona: Persona, n: int, rng: np.random.Generator) -> np.ndarray:
    """Persona offsets ``(T, 51)``: base x intensity x (1 +- asymmetry) x slow drift."""
    base = np.zeros(N_ARKIT)
    for ch, v in PERSONAS[persona.name][1].items():
        side = (
            1.0 + persona.asymmetry
            if ch.endswith("Left")
            else 1.0 - persona.asymmetry
            if ch.endswith("Right")
            else 1.0
        )
        base[ARKIT_INDEX[ch]] = v * persona.intensity * side
    t = np.arange(n) / FPS
    drift = 1.0 + 0.12 * np.sin(2 * np.pi * rng.uniform(0.05, 0.15) * t + rng.uniform(0, 2 * np.pi))
    return drift[:, None] * base[None, :]


def blink_weights(n: int, rng: np.random.Generator) -> np.ndarray:
    """Spontaneous blinks (Poisson, about one per 3 s, ~0.2 s each), ``(T, 51)``."""
    out = np.zeros((n, N_ARKIT))
    t_s = 0.0
    shape = np.sin(np.linspace(0, np.pi, 7)) ** 2
    while True:
        t_s += rng.exponential(1.0 / BLINK_RATE_HZ)
        i = int(t_s * FPS)
        if i >= n:
            break
        seg = shape[: n - i]
        out[i : i + len(seg), ARKIT_INDEX["eyeBlinkLeft"]] += seg
        out[i : i + len(seg), ARKIT_INDEX["eyeBlinkRight"]] += seg
    return out


def face_parts(causes: dict[str, np.ndarray], persona: Persona,
               style_rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The predictable parts of a face, ``(T, 51)`` each before clipping: the persona's style
    (offsets and drift, drawn from ``style_rng``) and the body's reactions to ``causes``."""
    n = next(iter(causes.values())).shape[0]
    return style_weights(persona, n, style_rng), reaction_weights(causes)


def author_face(
    causes: dict[str, np.ndarray],
    persona: Persona,
    style_rng: np.random.Generator,
    noise_rng: np.random.Generator,
    unpredictable: bool = True,
) -> np.ndarray:
    """The clip's ARKit weights ``(T, 51)`` float32 in [0, 1].

    ``unpredictable=False`` leaves out the spontaneous blinks and the noise — the parts no model
    can infer from the body or the style — which gives the world's noise-floor oracle.
    """
    style, reactions = face_parts(causes, persona, style_rng)
    w = style + reactions
    n = len(w)
    if unpredictable:
        w = w + blink_weights(n, noise_rng)
        w += noise_rng.normal(0.0, NOISE_STD, size=w.shape)
    return np.clip(w, 0.0, 1.0).astype(np.float32)
