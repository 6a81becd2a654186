"""Least-squares integration of edge vectors (the paper's eq. 5), factor once, solve many.

    minimise  || D u - e ||^2 + mu || u - g ||^2

D is the oriented incidence matrix (E, n), e the blended edge vectors, g a
guide (the target sculpt for the neutral's fidelity term, the direct blend of
offsets for screened expressions). With mu = 0 the solution is defined up to
one translation per connected component: one vertex per component is held at
zero and each component is then moved so that its mean is the requested one.
With mu > 0 the normal equations (D^T D + mu I) u = D^T e + mu g have a unique
solution whose component means equal the guide's (1^T D^T = 0 on a component).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .sparse_solve import SPDFactor
from .topology import Topology


class Integrator:
    """One factorization of the integration system, reused for every right-hand side."""

    def __init__(self, topology: Topology, screen: float = 0.0):
        if screen < 0:
            raise ValueError(f"screen weight must be >= 0, got {screen}")
        self.topology = topology
        self.screen = float(screen)
        lap = topology.graph_laplacian
        comp = topology.component
        if self.screen > 0:
            self._free = None
            self._factor = SPDFactor(lap + self.screen * sp.identity(topology.n_points))
        else:
            anchors = np.unique(comp, return_index=True)[1]
            free = np.ones(topology.n_points, dtype=bool)
            free[anchors] = False
            self._free = np.flatnonzero(free)
            self._factor = SPDFactor(lap[self._free][:, self._free])
        self._counts = np.bincount(comp, minlength=topology.n_components).astype(np.float64)

    def component_means(self, values: np.ndarray) -> np.ndarray:
        """(C, k) mean of ``values`` (n, k) over each connected component."""
        comp = self.topology.component
        return np.stack(
            [np.bincount(comp, weights=values[:, j], minlength=self.topology.n_components) for j in range(values.shape[1])],
            axis=1,
        ) / self._counts[:, None]

    def solve(self, edge_vectors: np.ndarray, guide: np.ndarray | None = None, means: np.ndarray | None = None) -> np.ndarray:
        """Integrate edge vectors.

        edge_vectors : (E, k) target value of ``u[j] - u[i]`` for each edge (i, j)
        guide : (n, k), required when the integrator is screened (mu > 0)
        means : (C, k) mean of each component's result, required when mu = 0
        returns : (n, k)
        """
        return self.solve_divergence(self.topology.incidence.T @ edge_vectors, guide, means)

    def solve_divergence(self, rhs: np.ndarray, guide: np.ndarray | None = None, means: np.ndarray | None = None) -> np.ndarray:
        """As ``solve``, given ``D^T e`` (n, k) directly (callers with sparse e build it cheaply)."""
        if self.screen > 0:
            return self._factor.solve(rhs + self.screen * guide)
        u = np.zeros(rhs.shape)
        u[self._free] = self._factor.solve(rhs[self._free])
        shift = means - self.component_means(u)
        return u + shift[self.topology.component]
