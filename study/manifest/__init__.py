"""The study package on disk: the manifest (records ``model``, ``reader``, ``writer``; the one
reader of validated input ``fields``, shared with the study TOML), video probing (``media``) and
``b2f study check`` (``check``, ``cli``). Standard library only (plus numpy / ffmpeg for probing)."""
