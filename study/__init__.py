"""Perceptual studies: stimulus builder, HIT server and crowd platforms.

The web server side never imports torch or pyrender; the builder imports them lazily.
"""
