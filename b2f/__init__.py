"""B2F: body-to-face motion generation with style reference (model, data, training, inference).

Importing this package is cheap: torch and the other heavy dependencies are imported only by the
submodules that need them.
"""

__version__ = "0.1.0"
