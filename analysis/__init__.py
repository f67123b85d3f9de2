"""Analysis of perceptual-study responses: exclusions, preference distributions, statistics, figures.

Never imports torch or pyrender.
"""
