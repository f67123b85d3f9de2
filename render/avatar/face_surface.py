"""The face rig's head surface, feature anchors and shape helpers (head frame: metres, origin at
the head centre, y up, +z forward, +x the character's left); :mod:`render.avatar.face` builds the
rig on them."""

from __future__ import annotations

import functools

import numpy as np

from b2f.arkit.names import ARKIT_INDEX, N_ARKIT
from render.avatar.geometry import ellipsoid

#: head shape (half extents of the skull ellipsoid) and feature anchors, metres
HEAD_RADII = (0.098, 0.118, 0.104)
EYE_Y = -0.004
EYE_X = 0.037
EYE_RADIUS = 0.0200
MOUTH_Y = -0.066
MOUTH_HALF_WIDTH = 0.029
NOSE_Y = -0.034

LIP = (0.76, 0.40, 0.40)
MOUTH_INSIDE = (0.22, 0.06, 0.07)
TEETH = (0.97, 0.96, 0.92)
BROW = (0.24, 0.15, 0.10)
LASH = (0.10, 0.07, 0.06)
IRIS = (0.30, 0.20, 0.12)
PUPIL = (0.04, 0.03, 0.03)
SCLERA = (0.97, 0.97, 0.96)
CREASE = (0.62, 0.40, 0.33)

N_LIP = 21  # points along each lip
N_RING = 6
N_BROW = 9
LID_POLAR = 7  # rows of a lid shell
LID_AZ = 13  # columns of a lid shell



@functools.lru_cache(maxsize=64)
def taper(n: int, power: float = 0.6, floor: float = 0.15) -> np.ndarray:
    """A ``(n,)`` radius profile: 1 in the middle, ``floor`` at the ends (cached, read-only)."""
    s = np.linspace(-1.0, 1.0, n)
    out = floor + (1.0 - floor) * (1.0 - np.abs(s) ** 2) ** power
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=64)
def lin(a: float, b: float, n: int) -> np.ndarray:
    """Cached read-only ``np.linspace(a, b, n)``."""
    out = np.linspace(a, b, n)
    out.flags.writeable = False
    return out


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


class Weights:
    """Named access to one frame of ARKit weights (clipped to [0, 1])."""

    def __init__(self, w: np.ndarray) -> None:
        if w.shape != (N_ARKIT,):
            raise ValueError(f"ARKit weights must be ({N_ARKIT},), got {w.shape}")
        self._w = np.clip(np.nan_to_num(np.asarray(w, dtype=np.float64)), 0.0, 1.0)

    def __getitem__(self, name: str) -> float:
        return float(self._w[ARKIT_INDEX[name]])

    def side(self, stem: str, sign: int) -> float:
        """``stem + 'Left'`` for ``sign = +1`` (the character's left), ``'Right'`` for -1."""
        return self[stem + ("Left" if sign > 0 else "Right")]


def head_surface_z(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Front surface depth of the (chin-tapered) skull at head-frame ``(x, y)``."""
    a, b, c = HEAD_RADII
    ax = a * chin_taper(y)
    q = 1.0 - (x / ax) ** 2 - (y / b) ** 2
    return c * np.sqrt(np.maximum(q, 0.02)) * face_flatten(y)


def chin_taper(y: np.ndarray) -> np.ndarray:
    # the lower face is narrower than the skull
    return 1.0 - 0.22 * smoothstep(-np.asarray(y) / HEAD_RADII[1])


def face_flatten(y: np.ndarray) -> np.ndarray:
    return 1.0 - 0.06 * smoothstep(-np.asarray(y) / HEAD_RADII[1] * 1.5)



def on_surface(xs: np.ndarray, ys: np.ndarray, offset) -> np.ndarray:
    zs = head_surface_z(np.asarray(xs), np.asarray(ys)) + offset
    return np.stack(np.broadcast_arrays(xs, ys, zs), 1).astype(np.float64)


def unit_sphere(n_lat: int, n_lon: int) -> np.ndarray:
    return ellipsoid((0, 0, 0), (1, 1, 1), (1, 1, 1), n_lat, n_lon).vertices.astype(np.float64)


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def lid_shell(center: np.ndarray, r: float, polar0: float, polar1: float, rows: int = LID_POLAR) -> np.ndarray:
    """Rows of a spherical shell around an eye between two polar angles (degrees from +y),
    covering the front of the eye; ``(rows * LID_AZ, 3)``.

    The lid edge (``polar1`` of an upper lid, ``polar0`` of a lower one) is arched: it runs
    towards the eye's equator at the corners, which gives the almond outline.
    """
    az = np.radians(lin(-78.0, 78.0, LID_AZ))
    arch = (np.abs(az) / np.radians(78.0)) ** 2  # 0 at the centre, 1 at the corners
    upper = polar0 < 1.0
    if upper:
        edge = polar1 + (96.0 - polar1) * 0.45 * arch
        start = np.full_like(az, polar0)
        pol = start[None] + (edge - start)[None] * lin(0.0, 1.0, rows)[:, None]
    else:
        edge = polar0 - (polar0 - 96.0) * 0.45 * arch
        end = np.full_like(az, polar1)
        pol = edge[None] + (end - edge)[None] * lin(0.0, 1.0, rows)[:, None]
    if rows == 1:  # the lash line along the edge
        pol = edge[None]
    p = np.radians(pol)
    a = np.broadcast_to(az[None], p.shape)
    v = np.stack([np.sin(p) * np.sin(a), np.cos(p), np.sin(p) * np.cos(a)], -1).reshape(-1, 3)
    return v * r + center
