"""Numerics of blendsynth: numpy and scipy only, no USD, no images.

Every function here takes and returns plain arrays so that it can be tested on
hand-made meshes.
"""
