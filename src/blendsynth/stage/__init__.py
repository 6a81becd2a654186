"""The USD edge of blendsynth: the only package that imports ``pxr``."""
