"""Evaluation: the paper's measures (``metrics``), the ridge anchor (``ridge``), the synthetic world's
noise floor (``noise_floor``), the comparison table (``evaluate``) and ``b2f evaluate`` (``cli``)."""
