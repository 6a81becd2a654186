"""Back from samples to every vertex: harmonic interpolation along the surface.

Weights known at the sample seeds are extended to the other vertices by the
discrete harmonic function of the mesh graph (L_ff x_f = -L_fs x_s with the
uniform graph Laplacian). It follows edges only, so values never cross a slit
such as the gap between the lips or the lids, however close the two sides are
in space; constants are harmonic, so convex rows stay convex (rows sum to one
and, by the maximum principle, stay non-negative).
"""

from __future__ import annotations

import numpy as np

from .simplex import project_rows_to_simplex
from .sparse_solve import SPDFactor
from .topology import Topology


def harmonic_interpolate(topology: Topology, seeds: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Extend per-seed values to all vertices.

    seeds : (S,) vertex ids, at least one in every connected component
    values : (S, K) values at the seeds
    returns : (n, K)
    """
    n = topology.n_points
    values = np.asarray(values, dtype=np.float64)
    out = np.zeros((n, values.shape[1]))
    out[seeds] = values
    free = np.ones(n, dtype=bool)
    free[seeds] = False
    if free.any():
        lap = topology.graph_laplacian
        fi = np.flatnonzero(free)
        lff = lap[fi][:, fi]
        lfs = lap[fi][:, seeds]
        out[fi] = SPDFactor(lff).solve(-(lfs @ values))
    return out


def interpolate_weights(topology: Topology, seeds: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Harmonic extension of convex weight rows, projected back onto the simplex
    (which only removes rounding)."""
    return project_rows_to_simplex(harmonic_interpolate(topology, seeds, weights))
