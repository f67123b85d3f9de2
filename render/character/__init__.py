"""Bring your own character: glTF 2.0 / GLB / VRM 0.x and 1.0 (``docs/character.md``).

Modules, one job each: :mod:`~render.character.gltf_io` (reading glTF with pygltflib, refusals),
:mod:`~render.character.vrm` (VRM humanoid and expression tables), :mod:`~render.character.model`
(one world rest-pose mesh with skin weights, morphs and colours), :mod:`~render.character.mapping`
(SMPL-X joints and ARKit names -> the character's), :mod:`~render.character.skinning` (LBS and
morphs), :mod:`~render.character.pose` (retargeting through both rest poses, the posed joints),
:mod:`~render.character.rig` (a loaded, mapped character), :mod:`~render.character.motion` (a clip
for the renderer), :mod:`~render.character.check` (the report and preview sheet),
:mod:`~render.character.cli` (``b2f character check`` / ``pose``), :mod:`~render.character.synthetic` with
:mod:`~render.character.gltf_writer` (the test humanoid).
"""
