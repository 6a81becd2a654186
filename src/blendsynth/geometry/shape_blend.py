"""The per-shape arithmetic of the synthesis: the characters' offsets gathered on the
vertices a shape touches, their direct blend, and the divergence of their blended
edge vectors (and, for ``descriptors.vertex_residuals``, the compiled module).

numpy only, with the same steps compiled (``_shape_kernel.c``, an optional
extension: without a C compiler at install time the numpy path runs). Both
take the sums over the characters in order, k = 0, 1, ..., and the
divergence's sums per vertex in edge order, so they give the same bits.

Layout: ``d`` is (T, K, 3) vertex-major, the K characters' offsets at the T
touched vertices (local numbering); ``w`` is (T, K) their weights.
"""

from __future__ import annotations

import numpy as np

from . import kernels


def kernel(*arrays):
    """The compiled module, after checking what it reads and writes is C-contiguous
    (float64 or int64, as it assumes); None for the numpy path."""
    _shape_kernel = kernels.get("_shape_kernel")  # (the compiled _shape_kernel.c; None: numpy, the same bits)
    if _shape_kernel is None:
        return None
    for a, kind in arrays:
        if a.dtype != kind or not a.flags.c_contiguous:
            raise ValueError(f"shape_blend: expected a C-contiguous {np.dtype(kind)} array, got {a.dtype}")
    return _shape_kernel


def moving_rows(v: np.ndarray, tol: float) -> tuple[np.ndarray, int]:
    """(rows of (m, 3) float64 offsets ``v`` longer than ``tol``, the first row that is not
    finite or -1). A finite row too long to square moves.

    numpy path: a row that moves has a nonzero component, so the exact test
    runs only on those rows (a byte-wise OR of ``v != 0``: a few times cheaper
    than a squared norm of every row, when shapes move a part of the mesh; NaN
    compares unequal to 0, so non-finite rows are among the candidates).
    """
    compiled = kernel((v, np.float64))
    if compiled is not None:
        mask = np.empty(len(v), dtype=np.uint8)
        bad = compiled.moving(v, float(tol) ** 2, mask)
        return np.flatnonzero(mask), bad
    nz = (v != 0).view(np.uint8)
    rows = np.flatnonzero(nz[:, 0] | nz[:, 1] | nz[:, 2])
    part = v[rows]
    sq = np.einsum("ij,ij->i", part, part)
    bad = -1
    if not np.isfinite(sq).all():
        rows_bad = ~np.isfinite(v).all(axis=1)
        if rows_bad.any():  # (else finite offsets too large to square: they move)
            bad = int(np.argmax(rows_bad))
    return rows[sq > tol**2], bad


def put(d: np.ndarray, col: int, local: np.ndarray, indices: np.ndarray, values: np.ndarray) -> None:
    """d[local[p], col] = the offsets listed at point p, for the listed points with local[p] >= 0
    (dense offsets: ``indices`` the touched points, ``values`` their rows).

    local : (n,) int64, -1 where a point is not touched; indices (m,) int64, values (m, 3) float64.
    """
    compiled = kernel((d, np.float64), (local, np.int64), (indices, np.int64), (values, np.float64))
    if compiled is not None:
        compiled.scatter(d, col, d.shape[1], local, indices, values)
        return
    at = local[indices]
    on = at >= 0
    d[at[on], col] = values[on]


def blend(d: np.ndarray, w: np.ndarray, edges: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(direct, rhs): the direct blend sum_k w_k d_k at ``rows`` (M, 3), and (T, 3) ``D^T e`` of
    the blended edge vectors on ``edges`` (local (E, 2), i < j not required):
    e = sum_k w_e,k (d_k[j] - d_k[i]), w_e,k the mean of the endpoints' weights.

    d : (T, K, 3) C-contiguous float64; w : (T, K) C-contiguous float64.
    """
    t, k = w.shape
    edges = np.ascontiguousarray(edges, dtype=np.int64)
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    compiled = kernel((d, np.float64), (w, np.float64))
    if compiled is not None:
        direct = np.empty((len(rows), 3))
        rhs = np.empty((t, 3))
        compiled.blend(d, w, edges, rows, direct, rhs, k)
        return direct, rhs
    prod = d[rows] * w[rows][:, :, None]  # w_k d_k, then summed k = 0, 1, ... as the kernel does
    direct = prod[:, 0].copy()
    for c in range(1, k):
        direct += prod[:, c]
    i, j = edges[:, 0], edges[:, 1]
    prod = d[j] - d[i]
    prod *= 0.5 * (w[i] + w[j])[:, :, None]
    e = prod[:, 0].copy()
    for c in range(1, k):
        e += prod[:, c]
    rhs = np.stack([np.bincount(j, e[:, c], t) - np.bincount(i, e[:, c], t) for c in range(3)], axis=1)
    return direct, rhs
