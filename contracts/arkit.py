"""The ARKit blendshape weights' width, as every room reads and writes them.

The FLAME -> ARKit converter outputs :data:`ARKIT_DIM` weights in ``b2f.arkit.names.ARKIT_NAMES``
order (``(T, 51)`` files of the synthetic world, the study's ARKit faces); exports add
``tongueOut`` (= 0) for the 52-name Live Link Face layout (:data:`LIVE_LINK_DIM`).
"""

from __future__ import annotations

#: ARKit weights per frame, the converter's order (without ``tongueOut``)
ARKIT_DIM = 51
#: the Live Link Face layout: the 51 weights and ``tongueOut``
LIVE_LINK_DIM = ARKIT_DIM + 1
