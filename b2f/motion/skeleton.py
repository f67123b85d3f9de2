"""The SMPL-X kinematic tree, an embedded default rest skeleton, and user model files.

The default rest skeleton approximates the joint positions of the gender-neutral SMPL-X template
at zero shape (betas = 0), in the template's own frame: metres, y up, the body facing +z, the
character's left on +x, the origin near the chest (the pelvis sits at y = -0.35), as in
Motion-X, whose ``trans`` is added to the pelvis of this frame. The numbers were entered by hand
as an approximation of the template's proportions (no model file was available to check them;
expect differences of a few centimetres, see ``docs/data.md``); they are not the SMPL-X model
itself, which is licensed and not shipped. For exact joints, load your own model file with
:func:`load_model_skeleton`.
"""

from __future__ import annotations

import logging
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

#: SMPL-X joint names (the first 55 of the smplx package's list; SMPL-H has the first 22 and the
#: 30 hand joints, without jaw and eyes)
SMPLX_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "jaw", "left_eye_smplhf", "right_eye_smplhf",
    "left_index1", "left_index2", "left_index3", "left_middle1", "left_middle2", "left_middle3",
    "left_pinky1", "left_pinky2", "left_pinky3", "left_ring1", "left_ring2", "left_ring3",
    "left_thumb1", "left_thumb2", "left_thumb3",
    "right_index1", "right_index2", "right_index3", "right_middle1", "right_middle2",
    "right_middle3", "right_pinky1", "right_pinky2", "right_pinky3", "right_ring1", "right_ring2",
    "right_ring3", "right_thumb1", "right_thumb2", "right_thumb3",
)  # fmt: skip

#: the 22 body joints (root + the 21 of ``pose_body``), SMPL/SMPL-H/SMPL-X order
BODY_JOINT_NAMES: tuple[str, ...] = SMPLX_JOINT_NAMES[:22]
N_BODY_POSE_JOINTS = 21

#: joint order of the 144-dim feature used for the authors' training data (wrists twice)
FEATURE_JOINTS: tuple[str, ...] = (
    "pelvis", "left_ankle", "right_ankle", "left_foot", "right_foot", "head",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_wrist", "right_wrist",
)  # fmt: skip
#: the authors' Blender real-time list (last two entries differ; train/runtime mismatch)
FEATURE_JOINTS_RUNTIME: tuple[str, ...] = FEATURE_JOINTS[:10] + ("left_index1", "right_index1")

# Default rest skeleton: name -> (parent name, x, y, z) in metres (see module docstring).
_DEFAULT_REST: tuple[tuple[str, str | None, float, float, float], ...] = (
    ("pelvis", None, 0.003, -0.351, 0.012),
    ("left_hip", "pelvis", 0.061, -0.444, -0.014),
    ("right_hip", "pelvis", -0.060, -0.455, -0.009),
    ("spine1", "pelvis", 0.000, -0.240, -0.020),
    ("left_knee", "left_hip", 0.116, -0.822, -0.001),
    ("right_knee", "right_hip", -0.110, -0.826, -0.005),
    ("spine2", "spine1", 0.005, -0.105, 0.005),
    ("left_ankle", "left_knee", 0.078, -1.220, -0.050),
    ("right_ankle", "right_knee", -0.080, -1.220, -0.045),
    ("spine3", "spine2", 0.003, -0.050, 0.020),
    ("left_foot", "left_ankle", 0.117, -1.279, 0.068),
    ("right_foot", "right_ankle", -0.117, -1.280, 0.070),
    ("neck", "spine3", -0.002, 0.115, -0.025),
    ("left_collar", "spine3", 0.075, 0.035, -0.010),
    ("right_collar", "spine3", -0.075, 0.035, -0.012),
    ("head", "neck", 0.010, 0.260, -0.005),
    ("left_shoulder", "left_collar", 0.170, 0.070, -0.020),
    ("right_shoulder", "right_collar", -0.170, 0.070, -0.020),
    ("left_elbow", "left_shoulder", 0.430, 0.040, -0.040),
    ("right_elbow", "right_shoulder", -0.430, 0.040, -0.040),
    ("left_wrist", "left_elbow", 0.690, 0.045, -0.045),
    ("right_wrist", "right_elbow", -0.690, 0.045, -0.045),
    ("jaw", "head", 0.002, 0.245, 0.035),
    ("left_eye_smplhf", "head", 0.031, 0.330, 0.080),
    ("right_eye_smplhf", "head", -0.031, 0.330, 0.080),
    ("left_index1", "left_wrist", 0.785, 0.035, -0.020),
    ("right_index1", "right_wrist", -0.785, 0.035, -0.020),
)

#: height of the foot joints above the soles in the default skeleton (metres); the synthetic
#: world puts the soles on y = 0
DEFAULT_FOOT_HEIGHT = 0.05


@dataclass(frozen=True)
class Skeleton:
    """A kinematic tree with rest joint positions.

    Attributes
    ----------
    names : joint names, parents before children.
    parents : ``(J,)`` int, parent index per joint, -1 for the root (index 0).
    rest_joints : ``(J, 3)`` float, rest positions in metres (y up) in the model frame.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    rest_joints: np.ndarray

    def __post_init__(self) -> None:
        j = len(self.names)
        if self.parents.shape != (j,) or self.rest_joints.shape != (j, 3):
            raise ValueError(
                f"skeleton: {j} names but parents {self.parents.shape}, rest_joints {self.rest_joints.shape}"
            )
        if (
            self.parents[0] != -1
            or np.any(self.parents[1:] >= np.arange(1, j))
            or np.any(self.parents[1:] < 0)
        ):
            raise ValueError(
                "skeleton: joint 0 must be the root and every parent must precede its child"
            )

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; ``ValueError`` if absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"skeleton has no joint {name!r}") from None

    def indices(self, names: tuple[str, ...] | list[str]) -> list[int]:
        """Indices of several joints (e.g. :data:`FEATURE_JOINTS`)."""
        return [self.index(n) for n in names]

    def bone_offsets(self) -> np.ndarray:
        """``(J, 3)`` rest offset of each joint from its parent (the root's own position)."""
        off = self.rest_joints.copy()
        off[1:] -= self.rest_joints[self.parents[1:]]
        return off


def default_skeleton() -> Skeleton:
    """The embedded default rest skeleton (27 joints: 22 body, jaw, two eyes, two index1)."""
    names = tuple(row[0] for row in _DEFAULT_REST)
    index = {n: i for i, n in enumerate(names)}
    parents = np.array(
        [-1 if p is None else index[p] for _, p, *_ in _DEFAULT_REST], dtype=np.int64
    )
    rest = np.array([row[2:] for row in _DEFAULT_REST], dtype=np.float64)
    return Skeleton(names=names, parents=parents, rest_joints=rest)


def _read_model_dict(path: Path) -> dict:
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=True) as z:
                return {k: z[k] for k in z.files}
        if suffix == ".pkl":
            with path.open("rb") as fh:
                return pickle.load(fh, encoding="latin1")
    except (OSError, ValueError, pickle.UnpicklingError, EOFError) as exc:
        raise ValueError(f"{path}: unreadable model file ({exc})") from None
    raise ValueError(f"{path}: model file must be .npz or .pkl, got {suffix or 'no suffix'!r}")


def _dense(a: object) -> np.ndarray:
    if hasattr(a, "toarray"):  # scipy sparse J_regressor in the .pkl files
        a = a.toarray()
    return np.asarray(a, dtype=np.float64)


def load_model_skeleton(path: str | Path) -> Skeleton:
    """Rest skeleton of a user's SMPL-X or SMPL-H model file (zero shape).

    Rest joints = ``J_regressor @ v_template``; parents from ``kintree_table[0]``. Joint names are
    SMPL-X's for 55 joints, SMPL-H's (22 body + 30 hand joints) for 52, else ``joint_<i>``.

    Parameters
    ----------
    path : ``.npz`` or ``.pkl`` with keys ``v_template (V, 3)``, ``J_regressor (J, V)``,
        ``kintree_table (2, J)``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: model file not found")
    data = _read_model_dict(path)
    missing = [k for k in ("v_template", "J_regressor", "kintree_table") if k not in data]
    if missing:
        raise ValueError(f"{path}: not an SMPL-family model file (missing {', '.join(missing)})")
    v = _dense(data["v_template"])
    reg = _dense(data["J_regressor"])
    kin = np.asarray(data["kintree_table"]).astype(np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or reg.ndim != 2 or reg.shape[1] != v.shape[0]:
        raise ValueError(f"{path}: J_regressor {reg.shape} does not match v_template {v.shape}")
    n = reg.shape[0]
    if kin.shape != (2, n):
        raise ValueError(f"{path}: kintree_table has shape {kin.shape}, expected (2, {n})")
    parents = kin[0].copy()
    parents[0] = -1  # stored as 2**32-1 (uint) or -1
    if n == 55:
        names = SMPLX_JOINT_NAMES
    elif n == 52:
        names = BODY_JOINT_NAMES + SMPLX_JOINT_NAMES[25:]
    else:
        names = tuple(f"joint_{i}" for i in range(n))
        names = BODY_JOINT_NAMES + names[22:] if n >= 22 else names
    skel = Skeleton(names=tuple(names), parents=parents, rest_joints=reg @ v)
    logger.info("loaded %d-joint skeleton from %s", n, path)
    return skel
