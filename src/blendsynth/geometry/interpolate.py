"""Back from samples to every vertex: harmonic interpolation along the surface.

Weights known at the sample seeds are extended to the other vertices by the
discrete harmonic function of the mesh graph (L_ff x_f = -L_fs x_s with the
uniform graph Laplacian). It follows edges only, so values never cross a slit
such as the gap between the lips or the lids, however close the two sides are
in space; constants are harmonic, so convex rows stay convex (rows sum to one
and, by the maximum principle, stay non-negative).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .simplex import project_rows_to_simplex
from .sparse_solve import SPDFactor
from .topology import Topology


#: A warm solve whose trusted samples changed by at most this many seeds updates the
#: interpolation's factorization instead of making a new one (one solve with this
#: many extra columns costs less than a factorization; W1's nose edit changes one).
RESEED_MAX_CHANGE = 32
#: Columns L_FF^-1 L_Fr (one per seed a warm update frees or fixes) kept by a
#: factorization for later warm updates; past this many the memo is cleared.
RESPONSE_MEMO_COLUMNS = 4 * RESEED_MAX_CHANGE


class _Extension(ABC):
    """What every harmonic extension offers over its ``extend`` (``HarmonicInterpolator``, ``Reseeded``)."""

    seeds: np.ndarray

    @abstractmethod
    def extend(self, values: np.ndarray) -> np.ndarray:
        """(n, k) the harmonic extension of ``values`` (one row per seed)."""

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
        self._responses: dict[tuple[str, int], np.ndarray] = {}  # see Reseeded (memo=True)
        if self._free.size:
            self._lap_f = topology.graph_laplacian[self._free]  # L_F: the free rows (Reseeded uses them too)
            self._lfs = self._lap_f[:, self.seeds]
            self._factor = SPDFactor(self._lap_f[:, self._free])

    def reseeded(self, seeds: np.ndarray, max_change: int = RESEED_MAX_CHANGE, memo: bool = True) -> HarmonicInterpolator | Reseeded | None:
        """An interpolator for another seed set that reuses this factorization: itself
        when the seeds are the same, a ``Reseeded`` when at most ``max_change``
        seeds were added or removed, else None (factorize afresh). With ``memo``
        the update's per-seed columns are kept for the next update (a warm
        session's edits free or fix mostly the same few seeds); without, the
        result depends on ``seeds`` alone (a cold solve)."""
        seeds = np.asarray(seeds, dtype=np.int64)
        if self.same_seeds(seeds):
            return self
        if len(np.setxor1d(self.seeds, seeds)) > max_change or not self._free.size:
            return None
        return Reseeded(self, seeds, memo)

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

    def __init__(self, base: HarmonicInterpolator, seeds: np.ndarray, memo: bool = True):
        self.base = base
        self.memo = memo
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
        in_base = np.full(n, -1, dtype=np.int64)
        in_base[base.seeds] = np.arange(base.seeds.size)
        self._kept_in_base = in_base[self._kept]  # the kept seeds' columns of the base's L_FS

    def reseeded(self, seeds: np.ndarray, max_change: int = RESEED_MAX_CHANGE, memo: bool = True):
        return self.base.reseeded(seeds, max_change, memo)

    def _columns(self, c_f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """y = L_FF^-1 c_F, W = L_FF^-1 L_FR and G = L_FF^-1 E_A in one solve; with
        ``memo`` the columns of W and G a previous update solved are reused."""
        base, F, A, R = self.base, self.base._free, self._added, self._removed
        memo = base._responses if self.memo else {}
        want = [("R", int(r)) for r in R] + [("A", int(a)) for a in A]
        todo = [key for key in want if key not in memo]
        rhs = [c_f]
        r_new = [v for kind, v in todo if kind == "R"]
        a_new = [v for kind, v in todo if kind == "A"]
        if r_new:
            rhs.append(base._lap_f[:, r_new].toarray())
        if a_new:
            ea = np.zeros((F.size, len(a_new)))
            ea[self._free_index[a_new], np.arange(len(a_new))] = 1.0
            rhs.append(ea)
        sol = base._factor.solve(np.hstack(rhs))
        k = c_f.shape[1]
        solved = {key: sol[:, k + i].copy() for i, key in enumerate([("R", v) for v in r_new] + [("A", v) for v in a_new])}
        if self.memo:
            if len(memo) + len(solved) > RESPONSE_MEMO_COLUMNS:
                memo.clear()
            memo.update(solved)
        col = lambda key: solved[key] if key in solved else memo[key]  # noqa: E731
        w = np.stack([col(("R", int(r))) for r in R], axis=1) if R.size else np.zeros((F.size, 0))
        g = np.stack([col(("A", int(a))) for a in A], axis=1) if A.size else np.zeros((F.size, 0))
        return sol[:, :k], w, g

    def extend(self, values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=np.float64)
        base, lap = self.base, self.topology.graph_laplacian
        n, k = self.topology.n_points, values.shape[1]
        v = np.zeros((n, k))
        v[self.seeds] = values
        F, A, R, kept = base._free, self._added, self._removed, self._kept
        at_kept = np.zeros((base.seeds.size, k))  # the kept seeds' values in the base's seed order
        at_kept[self._kept_in_base] = v[kept]
        c_f = -(base._lfs @ at_kept)  # L_F,kept v_kept through the base's own L_FS (no column slicing)
        y, w, g = self._columns(c_f)
        ai = self._free_index[A]
        # rows R: (L_RR - L_RF W) x_R + (L_RF G) lam = c_R - L_RF y; constraints: -W_A x_R + G_A lam = v_A - y_A
        lap_r = lap[R]
        l_rf = lap_r[:, F]
        v_kept = np.zeros((n, k))
        v_kept[kept] = v[kept]
        c_r = -(lap_r @ v_kept)
        top = np.hstack([lap_r[:, R].toarray() - l_rf @ w, l_rf @ g]) if R.size else np.zeros((0, A.size))
        bottom = np.hstack([-w[ai], g[ai]])
        system = np.vstack([top, bottom])
        right = np.vstack([c_r - l_rf @ y, v[A] - y[ai]]) if R.size else v[A] - y[ai]
        unknown = np.linalg.solve(system, right) if system.size else np.zeros((0, k))
        x_r, lam = unknown[: R.size], unknown[R.size :]
        if R.size:
            y -= w @ x_r
        if A.size:
            y += g @ lam
        out = v  # (the seeds' rows hold their values already)
        out[F] = y
        out[R] = x_r
        out[self.seeds] = values  # the new seeds exactly (A's rows came out equal to rounding)
        return out
