"""The synthetic world (embedded default data): bodies that cause faces, personas that style them.

Public API: :func:`synth_clip`, :func:`generate_world` (in :mod:`b2f.synth.world`).
"""

from b2f.synth.world import SynthClip, WorldSummary, generate_world, synth_clip

__all__ = ["SynthClip", "WorldSummary", "generate_world", "synth_clip"]
