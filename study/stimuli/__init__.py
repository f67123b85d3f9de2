"""The stimulus builder (``b2f study build``): the study TOML read and validated, faces generated,
stimuli rendered in both side orders, the package written (``builder.build_study`` conducts the stages)."""
