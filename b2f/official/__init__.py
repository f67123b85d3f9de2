"""The authors' released weights: the key map into the ``faithful`` variant (``weights``), the one
restricted unpickler of their whole-module pickles (``unpickler``) and ``b2f import-official`` (``cli``)."""
