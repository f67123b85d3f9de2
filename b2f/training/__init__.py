"""Training a B2F model: 180-frame segments, the training data set, the losses, the training loop
(``train``) and ``b2f train`` (``cli``)."""
