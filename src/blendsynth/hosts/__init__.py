"""Whoever drives a job: batch (Dask), watch, the publishing hooks and pyblish plugins, the Blender extension.
Each calls the job layer; hosts never import each other (tests/test_layers.py)."""
