"""Motion data: the Motion-X clip (``motionx``), the SMPL-X skeleton, rotations and forward kinematics
of the body, the 53-dim face vector with its one official<->internal order map (``face``), and the
model's body and face features (``features``)."""
