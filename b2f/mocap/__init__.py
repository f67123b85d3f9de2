"""Bringing captured motion in: BVH and AMASS -> Motion-X clips retargeted to SMPL-X.

Modules, one job each: :mod:`~b2f.mocap.bvh_reader` (BVH parser), :mod:`~b2f.mocap.conventions`
(joint-name maps and mapping TOMLs), :mod:`~b2f.mocap.source` (source skeleton kinematics),
:mod:`~b2f.mocap.axes` (units and up axis), :mod:`~b2f.mocap.resample` (SLERP / linear to 30 fps),
:mod:`~b2f.mocap.retarget` (rest-pose retargeting onto SMPL-X), :mod:`~b2f.mocap.amass` (AMASS
``.npz``), :mod:`~b2f.mocap.importer` (``import_motion``), :mod:`~b2f.mocap.cache`
(``load_any_clip``), :mod:`~b2f.mocap.cli` (``b2f import-motion``). See ``docs/import.md``.
"""

from b2f.mocap.cache import ImportOptions, load_any_clip, load_any_directory
from b2f.mocap.importer import ImportInfo, import_motion, import_motion_info, write_motion_clip

__all__ = ["ImportInfo", "ImportOptions", "import_motion", "import_motion_info", "load_any_clip",
           "load_any_directory", "write_motion_clip"]
