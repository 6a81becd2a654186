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


class HarmonicInterpolator:
    """The harmonic extension from one set of seeds, factorized once for any number of value sets.

    seeds : (S,) vertex ids, at least one in every connected component
    """

    def __init__(self, topology: Topology, seeds: np.ndarray):
        self.topology = topology
        self.seeds = np.asarray(seeds, dtype=np.int64)
        n = topology.n_points
        free = np.ones(n, dtype=bool)
        free[self.seeds] = False
        self._free = np.flatnonzero(free)
        if self._free.size:
            lap = topology.graph_laplacian
            self._lfs = lap[self._free][:, self.seeds]
            self._factor = SPDFactor(lap[self._free][:, self._free])

    def same_seeds(self, seeds: np.ndarray) -> bool:
        return np.array_equal(self.seeds, seeds)

    def extend(self, values: np.ndarray) -> np.ndarray:
        """(n, K) the harmonic function equal to ``values`` (S, K) at the seeds."""
        values = np.asarray(values, dtype=np.float64)
        out = np.zeros((self.topology.n_points, values.shape[1]))
        out[self.seeds] = values
        if self._free.size:
            out[self._free] = self._factor.solve(-(self._lfs @ values))
        return out

    def weights(self, weights: np.ndarray) -> np.ndarray:
        """Harmonic extension of convex weight rows, projected back onto the simplex
        (which only removes rounding)."""
        return project_rows_to_simplex(self.extend(weights))


def harmonic_interpolate(topology: Topology, seeds: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Extend per-seed values (S, K) at ``seeds`` to all vertices: (n, K)."""
    return HarmonicInterpolator(topology, seeds).extend(values)


def interpolate_weights(topology: Topology, seeds: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Harmonic extension of convex weight rows, projected back onto the simplex."""
    return HarmonicInterpolator(topology, seeds).weights(weights)
