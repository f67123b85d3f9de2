"""Perceptual studies, one room per job: the stimulus builder (``stimuli/``), the study package on
disk (``manifest/``), the stimulus audit (``audit/``), the HIT server (``server/``), the crowd
platforms (``platforms/``) and simulated participants (``simulate/``).

The web server side never imports torch or pyrender; the builder loads them only when a build runs.
"""
