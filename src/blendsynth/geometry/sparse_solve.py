"""Factor a sparse symmetric positive definite matrix once, solve many times."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu


class SPDFactor:
    """A sparse LU of an SPD matrix, ordered and pivoted for symmetry.

    SuperLU with a minimum-degree ordering of A^T + A and diagonal pivoting is
    scipy's closest thing to a sparse Cholesky; on mesh Laplacians it is a
    few times faster than the default column ordering.
    """

    def __init__(self, matrix: sp.spmatrix):
        a = sp.csc_matrix(matrix, dtype=np.float64)
        self.size = a.shape[0]
        self._lu = splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}) if self.size else None

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x with A x = rhs, for rhs (size,) or (size, k)."""
        rhs = np.asarray(rhs, dtype=np.float64)
        if self._lu is None:
            return np.zeros_like(rhs)
        return self._lu.solve(rhs)
