"""The face rig: a stylised head whose features are driven by the 51 ARKit weights.

Coordinates are the head frame: metres, origin at the head centre, y up, +z forward (the face),
+x the character's left. Static pieces (eyeballs' whites, nose, ears, hair) are built once; the
skin, eyelids, lashes, brows, lips, mouth interior, teeth and creases are rebuilt every frame
with a fixed topology from the weights (:meth:`FaceRig.vertices`).

Weight -> feature map (L/R independent; "left" is the character's left, +x):

* brows: ``browInnerUp`` raises both inner ends, ``browOuterUp*`` the outer ends, ``browDown*``
  lowers the brow and pulls its inner end to the centre (with a vertical crease).
* eyes: ``eyeBlink*`` closes both lids, ``eyeWide*`` raises the upper lid, ``eyeSquint*`` and
  ``cheekSquint*`` raise the lower lid; ``eyeLook*`` rotate the eyeball.
* jaw: ``jawOpen`` drops the lower lip, lower teeth and chin; ``jawLeft/Right`` shift them.
* mouth: ``mouthSmile*`` / ``mouthFrown*`` move the corners up / down, ``mouthStretch*`` widens
  and lowers them, ``mouthPress*`` and ``mouthRoll*`` thin the lips, ``mouthPucker`` and
  ``mouthFunnel`` narrow, round and push the lips forward, ``mouthUpperUp*`` / ``mouthLowerDown*``
  part the lips (showing teeth), ``mouthLeft/Right`` shift the mouth, ``mouthClose`` closes the
  lips over an open jaw, ``mouthShrug*`` push the lips up, ``mouthDimple*`` pull the corners back.
* cheeks: ``cheekPuff`` inflates them, ``cheekSquint*`` and smiles raise them; smiles also draw
  the nasolabial folds.
* nose: ``noseSneer*`` lifts the nostrils, wrinkles the bridge and raises the upper lip.
"""

from __future__ import annotations

import numpy as np

from b2f.arkit.names import N_ARKIT
from render.avatar.face_surface import (
    BROW,
    CREASE,
    EYE_RADIUS,
    EYE_X,
    EYE_Y,
    HEAD_RADII,
    IRIS,
    LASH,
    LID_AZ,
    LID_POLAR,
    LIP,
    MOUTH_HALF_WIDTH,
    MOUTH_INSIDE,
    MOUTH_Y,
    N_BROW,
    N_LIP,
    N_RING,
    NOSE_Y,
    PUPIL,
    SCLERA,
    TEETH,
    Weights,
    chin_taper,
    face_flatten,
    head_surface_z,
    lid_shell,
    lin,
    on_surface,
    rot_x,
    rot_y,
    smoothstep,
    taper,
    unit_sphere,
)
from render.avatar.geometry import (
    Part,
    ellipsoid,
    grid_faces,
    merge,
    rgba,
    tube_faces,
    tube_vertices,
)


class FaceRig:
    """The stylised head: :attr:`faces` / :attr:`colors` are fixed, :meth:`vertices` gives the
    ``(N, 3)`` head-frame vertices for one frame of ARKit weights."""

    def __init__(self, skin: tuple[float, float, float], hair: tuple[float, float, float]) -> None:
        self.skin_color = skin
        self.hair_color = hair
        self._build_static()
        self._build_dynamic_topology()
        parts = [self._skin, self._static, self._dyn_template]
        merged, slices = merge(parts)
        self.faces = merged.faces
        self.colors = merged.colors
        self.n_vertices = merged.n_vertices
        self._slices = slices
        self.neutral = self.vertices(np.zeros(N_ARKIT, dtype=np.float32))

    # ------------------------------------------------------------------ static pieces
    def _build_static(self) -> None:
        a, b, c = HEAD_RADII
        skin = ellipsoid((0, 0, 0), (1, 1, 1), self.skin_color, n_lat=26, n_lon=32)
        u = skin.vertices.astype(np.float64)
        y = u[:, 1] * b
        v = np.stack([u[:, 0] * a * chin_taper(y), y, u[:, 2] * c * face_flatten(y)], 1)
        # a slightly squarer jaw/chin and a flatter back of the head
        v[:, 2] = np.where(v[:, 2] < 0, v[:, 2] * 0.92, v[:, 2])
        skin.vertices = v.astype(np.float32)
        col = skin.colors
        # rosy cheeks
        for sgn in (1, -1):
            d2 = ((v[:, 0] - sgn * 0.052) ** 2 + (v[:, 1] + 0.042) ** 2) / 0.02**2
            blush = np.exp(-d2)[:, None] * (v[:, 2:3] > 0)
            col[:, :3] = col[:, :3] * (1 - 0.25 * blush) + np.array([0.93, 0.55, 0.52]) * 0.25 * blush
        self._skin = skin
        self._skin_rest = v

        parts: list[Part] = []
        # eyeballs with iris and pupil (rotated per frame for gaze: kept in the dynamic set)
        # hair: a cap over the top and the back, cut above the forehead
        hair = ellipsoid((0, 0.006, -0.004), (a * 1.07, b * 1.06, c * 1.07), self.hair_color, n_lat=20, n_lon=28)
        hv = hair.vertices
        keep_v = (hv[:, 1] > 0.052) & ~((hv[:, 2] > 0.02) & (hv[:, 1] < 0.07))
        keep_v |= (hv[:, 2] < -0.01) & (hv[:, 1] > -0.06)
        keep_v |= (np.abs(hv[:, 0]) > a * 0.9) & (hv[:, 1] > 0.0) & (hv[:, 2] < 0.04)
        f = hair.faces
        hair.faces = f[keep_v[f].all(axis=1)]
        parts.append(hair)
        # ears
        for sgn in (1, -1):
            parts.append(ellipsoid((sgn * a * 0.97, -0.006, -0.008), (0.012, 0.026, 0.017), self.skin_color, 6, 10))
        self._static, _ = merge(parts)

    def _eyeball(self) -> Part:
        # poles on +/-z so the iris and pupil edges are latitude rings (round)
        eye = ellipsoid((0, 0, 0), (EYE_RADIUS,) * 3, SCLERA, n_lat=16, n_lon=20, rotation=rot_x(np.pi / 2))
        d = eye.vertices / EYE_RADIUS
        fwd = d[:, 2]
        eye.colors[fwd > np.cos(np.radians(37))] = (*IRIS, 1.0)
        eye.colors[fwd > np.cos(np.radians(17))] = (*PUPIL, 1.0)
        return eye

    # ------------------------------------------------------------------ dynamic pieces
    def _build_dynamic_topology(self) -> None:
        """Fixed topology of everything rebuilt per frame (in a fixed order)."""
        pieces: list[tuple[str, Part]] = []
        lid_faces = grid_faces(LID_POLAR, LID_AZ)
        n_lid = LID_POLAR * LID_AZ
        tube_n = lambda n: n * N_RING  # noqa: E731
        for sgn in (1, -1):
            pieces.append((f"eye{sgn}", self._eyeball()))
            for which in ("upper", "lower"):
                faces = lid_faces if which == "upper" else lid_faces[:, ::-1].copy()
                pieces.append((f"lid_{which}{sgn}", Part(np.zeros((n_lid, 3), np.float32), faces, rgba(self._lid_color(), n_lid))))
            pieces.append((f"lash{sgn}", Part(np.zeros((tube_n(LID_AZ), 3), np.float32), tube_faces(LID_AZ, N_RING), rgba(LASH, tube_n(LID_AZ)))))
            pieces.append((f"brow{sgn}", Part(np.zeros((tube_n(N_BROW), 3), np.float32), tube_faces(N_BROW, N_RING), rgba(BROW, tube_n(N_BROW)))))
        # creases: brow furrow (2), nose wrinkles (2), nasolabial folds (2), forehead lines (2)
        for name in ("furrow1", "furrow-1", "sneer1", "sneer-1", "fold1", "fold-1", "forehead0", "forehead1"):
            n = 5 if not name.startswith("forehead") else 9
            pieces.append((name, Part(np.zeros((tube_n(n), 3), np.float32), tube_faces(n, N_RING), rgba(CREASE, tube_n(n)))))
        nose = ellipsoid((0, 0, 0), (1, 1, 1), self.skin_color, 8, 12)
        pieces.append(("nose", nose))
        for sgn in (1, -1):
            pieces.append((f"nostril{sgn}", ellipsoid((0, 0, 0), (1, 1, 1), self.skin_color, 6, 8)))
        strip = grid_faces(3, N_LIP)
        n_strip = 3 * N_LIP
        pieces.append(("inside", Part(np.zeros((n_strip, 3), np.float32), strip, rgba(MOUTH_INSIDE, n_strip))))
        pieces.append(("teeth_up", Part(np.zeros((n_strip, 3), np.float32), strip, rgba(TEETH, n_strip))))
        pieces.append(("teeth_low", Part(np.zeros((n_strip, 3), np.float32), strip, rgba(TEETH, n_strip))))
        for which in ("lip_up", "lip_low"):
            pieces.append((which, Part(np.zeros((tube_n(N_LIP), 3), np.float32), tube_faces(N_LIP, N_RING), rgba(LIP, tube_n(N_LIP)))))
        merged, slices = merge([p for _, p in pieces])
        self._dyn_template = merged
        self._dyn = {name: sl for (name, _), sl in zip(pieces, slices, strict=False)}
        self._eye_rest = self._eyeball().vertices.astype(np.float64)
        self._unit_nose = nose.vertices.astype(np.float64)
        self._unit_nostril = unit_sphere(6, 8)

    def piece(self, name: str) -> slice:
        """Slice of :meth:`vertices` holding one rig piece: ``eye1``/``eye-1`` (left/right),
        ``lid_upper1``, ``lid_lower1``, ``lash1``, ``brow1``, ``furrow1``, ``sneer1``, ``fold1``
        (and their ``-1`` twins), ``forehead0``, ``forehead1``, ``nose``, ``nostril1``,
        ``inside``, ``teeth_up``, ``teeth_low``, ``lip_up``, ``lip_low``, or ``skin``."""
        if name == "skin":
            return self._slices[0]
        if name not in self._dyn:
            raise ValueError(f"face rig has no piece {name!r}")
        base = self._slices[2].start
        sl = self._dyn[name]
        return slice(base + sl.start, base + sl.stop)

    def _lid_color(self) -> tuple[float, float, float]:
        return tuple(0.94 * c for c in self.skin_color)  # type: ignore[return-value]

    # ------------------------------------------------------------------ per frame
    def vertices(self, arkit: np.ndarray) -> np.ndarray:
        """Head-frame vertices ``(N, 3)`` float32 for one frame of ARKit weights ``(51,)``."""
        w = Weights(arkit)
        out = np.empty((self.n_vertices, 3), dtype=np.float64)
        sl_skin, sl_static, sl_dyn = self._slices
        out[sl_skin] = self._skin_vertices(w)
        out[sl_static] = self._static.vertices
        dyn = np.empty((self._dyn_template.n_vertices, 3))
        self._dynamic_vertices(w, dyn)
        out[sl_dyn] = dyn
        return out.astype(np.float32)

    def _skin_vertices(self, w: Weights) -> np.ndarray:
        v = self._skin_rest.copy()
        x, y, z = v[:, 0], v[:, 1], v[:, 2]
        front = smoothstep(z / 0.03)
        drop = 0.030 * w["jawOpen"]
        # jaw: everything below the mouth line goes down (and a little back), smoothly
        below = smoothstep((MOUTH_Y + 0.004 - y) / 0.035) * smoothstep((z + 0.06) / 0.06)
        v[:, 1] -= drop * below
        v[:, 2] -= 0.25 * drop * below
        v[:, 0] += 0.012 * (w["jawLeft"] - w["jawRight"]) * below
        v[:, 2] += 0.008 * w["jawForward"] * below
        for sgn in (1, -1):
            smile = w.side("mouthSmile", sgn)
            d2 = ((x - sgn * 0.050) ** 2 + (y + 0.045) ** 2) / 0.024**2
            g = np.exp(-d2) * front
            v[:, 1] += g * (0.007 * w.side("cheekSquint", sgn) + 0.005 * smile)
            v[:, 2] += g * (0.016 * w["cheekPuff"] + 0.003 * smile)
            v[:, 0] += g * sgn * 0.010 * w["cheekPuff"]
        return v

    def _dynamic_vertices(self, w: Weights, out: np.ndarray) -> None:
        sneer = {s: w.side("noseSneer", s) for s in (1, -1)}
        self._eyes(w, out)
        self._brows(w, out)
        self._creases(w, out, sneer)
        self._nose(out, sneer)
        self._mouth(w, out, sneer)

    def _eyes(self, w: Weights, out: np.ndarray) -> None:
        """Eyeballs (turned by ``eyeLook*``), lids and lashes."""
        d = self._dyn
        for sgn in (1, -1):
            cx = sgn * EYE_X
            cz = float(head_surface_z(np.array(cx), np.array(EYE_Y))) - 0.0105
            center = np.array([cx, EYE_Y, cz])
            look_in, look_out = w.side("eyeLookIn", sgn), w.side("eyeLookOut", sgn)
            yaw = np.radians(25) * (look_out - look_in) * sgn
            pitch = np.radians(20) * (w.side("eyeLookUp", sgn) - w.side("eyeLookDown", sgn))
            out[d[f"eye{sgn}"]] = self._eye_rest @ rot_y(yaw).T @ rot_x(-pitch).T + center
            blink = w.side("eyeBlink", sgn)
            wide = w.side("eyeWide", sgn)
            squint = min(1.0, w.side("eyeSquint", sgn) + 0.6 * w.side("cheekSquint", sgn) + 0.25 * w.side("mouthSmile", sgn))
            # lid edges as polar angles from +y (degrees): the iris spans about 56..124
            upper = 60.0 - 24.0 * wide + 10.0 * squint + 38.0 * blink
            upper += 10.0 * w.side("browDown", sgn)
            lower = 117.0 - 14.0 * squint - 19.0 * blink + 5.0 * wide
            upper = min(upper, 101.0)
            lower = max(lower, upper + 0.8)
            r = EYE_RADIUS * 1.12
            out[d[f"lid_upper{sgn}"]] = lid_shell(center, r, 0.0, upper)
            out[d[f"lid_lower{sgn}"]] = lid_shell(center, r, lower, 172.0)
            edge = lid_shell(center, r * 1.03, 0.0, upper, rows=1)
            thick = np.full(LID_AZ, 0.0016) * taper(LID_AZ, 0.5, 0.35)
            out[d[f"lash{sgn}"]] = tube_vertices(edge, thick, thick, N_RING)

    def _brows(self, w: Weights, out: np.ndarray) -> None:
        d = self._dyn
        for sgn in (1, -1):
            down = w.side("browDown", sgn)
            inner_up = w["browInnerUp"]
            outer_up = w.side("browOuterUp", sgn)
            xi = sgn * (0.013 - 0.004 * down)
            xo = sgn * 0.062
            yi = EYE_Y + 0.031 + 0.016 * inner_up - 0.012 * down
            yo = EYE_Y + 0.030 + 0.014 * outer_up - 0.005 * down
            s = lin(0.0, 1.0, N_BROW)
            xs = xi + (xo - xi) * s
            arch = 0.006 * np.sin(np.pi * np.clip(s * 1.15, 0, 1)) * (1.0 - 0.5 * down)
            ys = yi + (yo - yi) * s + arch
            pts = on_surface(xs, ys, 0.003)
            ru = 0.0042 * taper(N_BROW, 0.4, 0.45)
            out[d[f"brow{sgn}"]] = tube_vertices(pts, ru, ru * 0.7, N_RING)

    def _creases(self, w: Weights, out: np.ndarray, sneer: dict[int, float]) -> None:
        """The brow furrow, the sneer wrinkles, the nasolabial folds and the forehead lines."""
        d = self._dyn
        furrow = max(w["browDownLeft"], w["browDownRight"])
        for sgn in (1, -1):
            ys = lin(EYE_Y + 0.022, EYE_Y + 0.040, 5)
            xs = sgn * (0.006 + 0.002 * lin(0.0, 1.0, 5))
            r = 0.0014 * furrow * taper(5, 0.5, 0.2)
            out[d[f"furrow{sgn}"]] = tube_vertices(on_surface(xs, ys, -0.0003), r, r * 0.6, N_RING)
            t = lin(0.0, 1.0, 5)
            xs = sgn * (0.010 + 0.006 * t)
            ys = NOSE_Y + 0.020 + 0.008 * t
            r = 0.0013 * sneer[sgn] * taper(5, 0.5, 0.2)
            out[d[f"sneer{sgn}"]] = tube_vertices(on_surface(xs, ys, -0.0003), r, r * 0.6, N_RING)
            smile = w.side("mouthSmile", sgn)
            fold = min(1.0, smile + 0.5 * sneer[sgn] + 0.4 * w.side("mouthStretch", sgn))
            xs = sgn * (0.022 + 0.016 * t - 0.002 * t**2)
            ys = NOSE_Y - 0.006 - 0.034 * t
            r = 0.0016 * fold * taper(5, 0.5, 0.2)
            out[d[f"fold{sgn}"]] = tube_vertices(on_surface(xs, ys, -0.0003), r, r * 0.6, N_RING)
        lift = min(1.0, 0.5 * w["browInnerUp"] + 0.25 * (w["browOuterUpLeft"] + w["browOuterUpRight"]))
        for k in (0, 1):
            xs = lin(-0.035, 0.035, 9)
            ys = EYE_Y + 0.058 + 0.011 * k + 0.003 * np.cos(xs / 0.035 * np.pi / 2)
            r = 0.0011 * lift * taper(9, 0.5, 0.1)
            out[d[f"forehead{k}"]] = tube_vertices(on_surface(xs, ys, -0.0003), r, r * 0.6, N_RING)

    def _nose(self, out: np.ndarray, sneer: dict[int, float]) -> None:
        d = self._dyn
        sneer_m = 0.5 * (sneer[1] + sneer[-1])
        nose_c = np.array([0.0, NOSE_Y + 0.002 * sneer_m, 0.0])
        nose_c[2] = float(head_surface_z(np.array(0.0), np.array(NOSE_Y))) + 0.002
        out[d["nose"]] = self._unit_nose * np.array([0.0125, 0.019, 0.017]) + nose_c
        for sgn in (1, -1):
            c = np.array([sgn * 0.0095, NOSE_Y - 0.009 + 0.004 * sneer[sgn], 0.0])
            c[2] = float(head_surface_z(c[:1], c[1:2])[0]) - 0.0005
            out[d[f"nostril{sgn}"]] = self._unit_nostril * np.array([0.0062 * (1 + 0.25 * sneer[sgn]), 0.0050, 0.0065]) + c

    def _mouth(self, w: Weights, out: np.ndarray, sneer: dict[int, float]) -> None:
        d = self._dyn
        jaw = w["jawOpen"]
        pucker, funnel = w["mouthPucker"], w["mouthFunnel"]
        close = w["mouthClose"]
        shift = 0.010 * (w["mouthLeft"] - w["mouthRight"]) + 0.008 * (w["jawLeft"] - w["jawRight"])
        corner_x, corner_y, corner_z = {}, {}, {}
        for sgn in (1, -1):
            smile, frown = w.side("mouthSmile", sgn), w.side("mouthFrown", sgn)
            stretch, press = w.side("mouthStretch", sgn), w.side("mouthPress", sgn)
            dimple = w.side("mouthDimple", sgn)
            width = MOUTH_HALF_WIDTH * (
                1.0 + 0.24 * smile + 0.32 * stretch + 0.10 * dimple + 0.06 * press - 0.42 * pucker - 0.30 * funnel
            )
            corner_x[sgn] = sgn * width + shift
            corner_y[sgn] = 0.014 * smile - 0.013 * frown - 0.005 * stretch + 0.002 * dimple
            corner_z[sgn] = -0.005 * smile - 0.003 * dimple - 0.002 * stretch
        s = lin(-1.0, 1.0, N_LIP)
        left = s > 0
        xs = 0.5 * (corner_x[1] - corner_x[-1]) * s + 0.5 * (corner_x[1] + corner_x[-1])
        cy = np.where(left, corner_y[1], corner_y[-1])
        line = MOUTH_Y + cy * np.abs(s) ** 1.6 + 0.003 * (w["mouthShrugUpper"] + w["mouthShrugLower"]) * (1 - s**2)
        bell = 1.0 - s**2
        roundness = 0.8 - 0.35 * max(pucker, funnel)
        open_shape = np.maximum(bell, 0.0) ** roundness
        up = {sgn: w.side("mouthUpperUp", sgn) + 0.7 * sneer[sgn] for sgn in (1, -1)}
        low = {sgn: w.side("mouthLowerDown", sgn) for sgn in (1, -1)}
        up_s = np.where(left, up[1], up[-1]) * (0.4 + 0.6 * smoothstep((1 - np.abs(s)) * 2.0))
        low_s = np.where(left, low[1], low[-1])
        drop = 0.030 * jaw * (1.0 - 0.85 * close)
        y_up = line + (0.0006 + 0.0065 * np.minimum(up_s, 1.0) + 0.0045 * funnel + 0.0015 * pucker) * open_shape
        y_low = line - (0.0006 + drop + 0.0070 * low_s + 0.0065 * funnel + 0.0015 * pucker) * open_shape
        press = 0.5 * (w["mouthPressLeft"] + w["mouthPressRight"])
        t_up = 0.0052 * (1.0 - 0.6 * w["mouthRollUpper"] - 0.55 * press + 0.45 * pucker + 0.2 * funnel)
        t_low = 0.0062 * (1.0 - 0.6 * w["mouthRollLower"] - 0.55 * press + 0.45 * pucker + 0.2 * funnel)
        cz = np.where(left, corner_z[1], corner_z[-1]) * np.abs(s) ** 1.5
        protrude = (0.013 * pucker + 0.009 * funnel) * bell**0.6 + cz
        lip_taper = taper(N_LIP, 0.45, 0.25)
        up_c = on_surface(xs, y_up + t_up * lip_taper * 0.85, 0.0035 + protrude)
        low_c = on_surface(xs, y_low - t_low * lip_taper * 0.85, 0.0035 + protrude)
        depth = 0.0055 * (1 + 0.4 * pucker)
        out[d["lip_up"]] = tube_vertices(up_c, t_up * lip_taper, depth * lip_taper, N_RING)
        out[d["lip_low"]] = tube_vertices(low_c, t_low * lip_taper, depth * lip_taper, N_RING)
        # mouth interior: a strip between the two lip lines, set back
        rows = lin(0.0, 1.0, 3)[:, None]
        ys = y_up[None, :] * (1 - rows) + y_low[None, :] * rows
        out[d["inside"]] = on_surface(np.tile(xs, 3), ys.ravel(), -0.001 + np.tile(protrude, 3) * 0.5)
        # teeth: upper row hangs from the upper lip; the lower row rides on the jaw
        gap = y_up - y_low
        upper_bottom = y_up - np.minimum(0.0085, 0.55 * gap)
        lower_top = np.maximum(y_low, np.minimum(upper_bottom, line - 0.0015 - drop * 0.85))
        lower_bottom = np.maximum(y_low, lower_top - 0.007)
        teeth_w = (np.abs(s) < 0.82).astype(float)
        xt = xs * 0.92
        z_t = 0.0002 + np.tile(protrude, 3) * 0.5
        ys = y_up[None, :] * (1 - rows) + (y_up - (y_up - upper_bottom) * teeth_w)[None, :] * rows
        out[d["teeth_up"]] = on_surface(np.tile(xt, 3), ys.ravel(), z_t)
        ys = lower_top[None, :] * (1 - rows) + (lower_top - (lower_top - lower_bottom) * teeth_w)[None, :] * rows
        out[d["teeth_low"]] = on_surface(np.tile(xt, 3), ys.ravel(), z_t)
