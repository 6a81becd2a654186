"""Shared fixtures: small hand-made and procedural meshes (fixed seeds); the fast tier's guard."""

from __future__ import annotations

import numpy as np
import pytest

import blendsynth.stage  # noqa: F401  (registers the schemas, as a USD-side user does before prim.ApplyAPI)
import procedural
from blendsynth.geometry.topology import Topology

# the fast tier's guard (an unmarked test over a second fails; tests/fast_tier_guard.py says how it counts);
# pytester: the guard's own tests run pytest on small test files
pytest_plugins = ["fast_tier_guard", "pytester"]


def grid_topology(rows: int, cols: int) -> Topology:
    """A rows x cols grid of quads."""
    vid = np.arange(rows * cols).reshape(rows, cols)
    quads = np.stack([vid[:-1, :-1], vid[:-1, 1:], vid[1:, 1:], vid[1:, :-1]], axis=-1).reshape(-1, 4)
    return Topology.from_faces(np.full(len(quads), 4), quads.ravel(), rows * cols)


def grid_points(rows: int, cols: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, cols), np.linspace(0, 1, rows))
    z = 0.2 * np.sin(3 * u + rng.uniform()) * np.cos(2 * v + rng.uniform())
    return np.stack([u.ravel(), v.ravel(), z.ravel()], axis=1)


@pytest.fixture(scope="session")
def face():
    """A small procedural face: slit mouth, eye holes, two eyeball components."""
    return procedural.face_layout(24, 24, eyeballs=True, sphere_res=6)


@pytest.fixture(scope="session")
def family(face):
    """Five characters of clearly different proportions, with their expressions."""
    params = procedural.random_params(5, seed=11)
    chars, expressions = procedural.character_family(face, params, spacing=25.0)
    return params, chars, expressions
