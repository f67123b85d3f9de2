"""Generated faces as files other tools read: ARKit CSV/JSON/NPZ, Motion-X ``.npy``, BVH (``faces``)
and ``b2f export-faces`` (``cli``)."""
