"""Least-squares integration of edge vectors (the paper's eq. 5), factor once, solve many.

    minimise  || D u - e ||^2 + sum_i mu_i || u_i - g_i ||^2

D is the oriented incidence matrix (E, n), e the blended edge vectors, g a
guide (the target sculpt for the neutral's proximity term, the direct blend of
offsets for screened expressions). With mu = 0 the solution is defined up to
one translation per connected component: one vertex per component is held at
zero and each component is then moved so that its mean is the requested one.
With mu > 0 the normal equations (D^T D + mu I) u = D^T e + mu g have a unique
solution (whose component means equal the guide's when mu is constant:
1^T D^T = 0 on a component). ``mu`` may be one number or one per vertex
(``sculpt_screen``: the resolution-free proximity term of the neutral).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .sparse_solve import SPDFactor
from .topology import Topology


class Integrator:
    """One factorization of the integration system, reused for every right-hand side."""

    def __init__(self, topology: Topology, screen: float | np.ndarray = 0.0):
        screen = np.asarray(screen, dtype=np.float64)
        if (screen < 0).any() or not np.isfinite(screen).all():
            raise ValueError(f"screen weights must be finite and >= 0, got min {screen.min() if screen.size else screen}")
        if screen.ndim == 1 and screen.shape != (topology.n_points,):
            raise ValueError(f"per-vertex screen weights should have shape ({topology.n_points},), shape is {screen.shape}")
        if screen.ndim == 1 and (screen <= 0).any():
            raise ValueError("per-vertex screen weights must all be > 0")
        self.topology = topology
        self.screen = float(screen) if screen.ndim == 0 else screen
        lap = topology.graph_laplacian
        comp = topology.component
        if screen.ndim == 1 or self.screen > 0:
            self._free = None
            self._factor = SPDFactor(lap + sp.diags(np.broadcast_to(screen, (topology.n_points,))))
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
        return (
            np.stack(
                [np.bincount(comp, weights=values[:, j], minlength=self.topology.n_components) for j in range(values.shape[1])],
                axis=1,
            )
            / self._counts[:, None]
        )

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
        if self._free is None:
            if guide is None:
                raise ValueError("a screened integrator (mu > 0) needs a guide")
            mu = self.screen if isinstance(self.screen, float) else self.screen[:, None]
            return self._factor.solve(rhs + mu * guide)
        u = np.zeros(rhs.shape)
        u[self._free] = self._factor.solve(rhs[self._free])
        shift = means - self.component_means(u)
        return u + shift[self.topology.component]


def sculpt_screen(topology: Topology, points: np.ndarray, keep_above: float) -> np.ndarray:
    """(n,) per-vertex weights mu_i of the proximity term that keeps ``points`` above a wavelength.

    The uniform graph Laplacian D^T D acts on a smooth field like a_i times
    the continuous -Laplacian, with a_i = 1/4 sum_j |x_j - x_i|^2 over the
    1-ring (exact on a regular quad or triangle grid). With mu_i = a_i k^2,
    k = 2 pi / lambda, the solution of min ||D u - e||^2 + sum mu_i |u_i - s_i|^2
    is the continuous screened Poisson problem -Lap u + k^2 u = -div e + k^2 s:
    it follows s at wavelengths above lambda and e below, the same on any
    mesh resolution, and scale-free when lambda is given relative to the
    model's size. Vertices on no edge take the median a (they then copy s).

    keep_above : lambda in the units of ``points`` (> 0, finite)
    """
    if not (np.isfinite(keep_above) and keep_above > 0):
        raise ValueError(f"keep_above must be a finite length > 0, got {keep_above}")
    e = topology.edges
    sq = np.einsum("ij,ij->i", points[e[:, 1]] - points[e[:, 0]], points[e[:, 1]] - points[e[:, 0]])
    a = 0.25 * (np.bincount(e[:, 0], sq, topology.n_points) + np.bincount(e[:, 1], sq, topology.n_points))
    lonely = a <= 0
    if lonely.all():
        a[:] = 1.0
    elif lonely.any():
        a[lonely] = np.median(a[~lonely])
    return a * (2.0 * np.pi / keep_above) ** 2
