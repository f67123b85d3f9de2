"""Offscreen rendering of study stimuli (pyrender + OSMesa/EGL).

Library modules never set ``PYOPENGL_PLATFORM``; entry points (``render.cli``, the stimulus
builder's workers) do, before pyrender is imported.
"""
