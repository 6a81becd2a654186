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


#: A warm solve whose trusted samples changed by at most this many seeds updates the
#: interpolation's factorization instead of making a new one (one solve with this
#: many extra columns costs less than a factorization; W1's nose edit changes one).
RESEED_MAX_CHANGE = 32


class _Extension:
    """What every harmonic extension offers over its ``extend``."""

    seeds: np.ndarray

    def same_seeds(self, seeds: np.ndarray) -> bool:
        return np.array_equal(self.seeds, seeds)

    def weights(self, weights: np.ndarray) -> np.ndarray:
        """Harmonic extension of convex weight rows, projected back onto the simplex
        (which only removes rounding)."""
        return project_rows_to_simplex(self.extend(weights))


class HarmonicInterpolator(_Extension):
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

    def reseeded(self, seeds: np.ndarray, max_change: int = RESEED_MAX_CHANGE) -> "HarmonicInterpolator | Reseeded | None":
        """An interpolator for another seed set that reuses this factorization: itself
        when the seeds are the same, a ``Reseeded`` when at most ``max_change``
        seeds were added or removed, else None (factorize afresh)."""
        seeds = np.asarray(seeds, dtype=np.int64)
        if self.same_seeds(seeds):
            return self
        if len(np.setxor1d(self.seeds, seeds)) > max_change or not self._free.size:
            return None
        return Reseeded(self, seeds)

    def extend(self, values: np.ndarray) -> np.ndarray:
        """(n, K) the harmonic function equal to ``values`` (S, K) at the seeds."""
        values = np.asarray(values, dtype=np.float64)
        out = np.zeros((self.topology.n_points, values.shape[1]))
        out[self.seeds] = values
        if self._free.size:
            out[self._free] = self._factor.solve(-(self._lfs @ values))
        return out

class Reseeded(_Extension):
    """The harmonic extension from seeds S' through the factorization of L_FF for other seeds S.

    With A = S' \\ S (newly fixed vertices, inside F) and R = S \\ S' (newly
    free, outside F): rows F carry unknown reactions at A, x_F = y - W x_R + G lam
    with y = L_FF^-1 c_F, W = L_FF^-1 L_FR and G = L_FF^-1 E_A (one solve with
    K + |R| + |A| columns), and a dense (|R| + |A|) system gives x_R and lam from
    rows R and the constraints x_A = v_A. The same Dirichlet problem, solved exactly.
    """

    def __init__(self, base: HarmonicInterpolator, seeds: np.ndarray):
        self.base = base
        self.topology = base.topology
        self.seeds = np.asarray(seeds, dtype=np.int64)
        n = self.topology.n_points
        old = np.zeros(n, dtype=bool)
        old[base.seeds] = True
        new = np.zeros(n, dtype=bool)
        new[self.seeds] = True
        self._added = np.flatnonzero(new & ~old)  # in F
        self._removed = np.flatnonzero(old & ~new)  # now free
        self._kept = np.flatnonzero(new & old)
        self._free_index = np.full(n, -1, dtype=np.int64)
        self._free_index[base._free] = np.arange(base._free.size)

    def reseeded(self, seeds: np.ndarray, max_change: int = RESEED_MAX_CHANGE):
        return self.base.reseeded(seeds, max_change)

    def extend(self, values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=np.float64)
        base, lap = self.base, self.topology.graph_laplacian
        n, k = self.topology.n_points, values.shape[1]
        v = np.zeros((n, k))
        v[self.seeds] = values
        F, A, R, kept = base._free, self._added, self._removed, self._kept
        lap_f = lap[F]
        c_f = -(lap_f[:, kept] @ v[kept])
        rhs = [c_f]
        if R.size:
            rhs.append(lap_f[:, R].toarray())
        ea = np.zeros((F.size, A.size))
        ea[self._free_index[A], np.arange(A.size)] = 1.0
        rhs.append(ea)
        sol = base._factor.solve(np.hstack(rhs))
        y, w, g = sol[:, :k], sol[:, k : k + R.size], sol[:, k + R.size :]
        ai = self._free_index[A]
        # rows R: (L_RR - L_RF W) x_R + (L_RF G) lam = c_R - L_RF y; constraints: -W_A x_R + G_A lam = v_A - y_A
        lap_r = lap[R]
        l_rf = lap_r[:, F]
        c_r = -(lap_r[:, kept] @ v[kept])
        top = np.hstack([lap_r[:, R].toarray() - l_rf @ w, l_rf @ g]) if R.size else np.zeros((0, A.size))
        bottom = np.hstack([-w[ai], g[ai]])
        system = np.vstack([top, bottom])
        right = np.vstack([c_r - l_rf @ y, v[A] - y[ai]]) if R.size else v[A] - y[ai]
        unknown = np.linalg.solve(system, right) if system.size else np.zeros((0, k))
        x_r, lam = unknown[: R.size], unknown[R.size :]
        out = v.copy()
        out[F] = y - w @ x_r + g @ lam
        out[R] = x_r
        out[self.seeds] = values  # the new seeds exactly (A's rows came out equal to rounding)
        return out


def interpolate_weights(topology: Topology, seeds: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Harmonic extension of convex weight rows, projected back onto the simplex."""
    return HarmonicInterpolator(topology, seeds).weights(weights)
