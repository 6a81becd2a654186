"""Exact least squares on the probability simplex, vectorized over a batch.

    minimize  f(w) = w^T G w - 2 b^T w + c   subject to  w >= 0,  sum(w) = 1

for a batch of symmetric PSD ``G`` (..., m, m). This is the paper's eq. 3 for
one vertex (or sample) and one candidate set of m characters.

The minimum of a convex quadratic over the simplex lies in the relative
interior of some face (a support set). On a face's affine hull the problem is
an unconstrained quadratic in m_s - 1 variables; its minimiser, when it lies
inside the face, is a candidate. Enumerating all 2^m - 1 faces and keeping the
best feasible candidate is exact (faces on which the reduced Hessian is
singular are skipped: a minimiser there is also attained on a smaller face).
Small faces are tried first and a larger one must beat them by more than a
rounding tolerance, so exact ties resolve to the sparsest weights.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from itertools import combinations

import numpy as np

from .transitions import DEGENERATE_PLANE

from . import kernels

#: The compiled set costs split over threads only with at least this many (sample, set)
#: problems a thread (each a handful of tiny solves: below that a thread costs more to start and
#: join than it saves; decision 018).
_PROBLEMS_PER_THREAD = 100_000

#: A candidate may undershoot zero by this fraction (of 1) and still count as feasible.
FEASIBILITY_TOL = 1e-10
#: A face's reduced Hessian is singular below this fraction of its scale.
SINGULAR_TOL = 1e-12
#: A larger face must improve the objective by this fraction of the problem's scale.
TIE_TOL = 1e-12


def simplex_lstsq(gram: np.ndarray, linear: np.ndarray, constant: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Solve a batch of simplex-constrained least-squares problems exactly.

    Parameters
    ----------
    gram : (..., m, m) float array, symmetric PSD
    linear : (..., m) float array
    constant : (...) float array, optional (default 0)

    Returns
    -------
    weights : (..., m) the minimisers, rows >= 0 summing to 1
    objective : (...) ``w^T G w - 2 b^T w + c`` at the minimiser
    """
    gram = np.asarray(gram, dtype=np.float64)
    linear = np.asarray(linear, dtype=np.float64)
    m = gram.shape[-1]
    batch = gram.shape[:-2]
    c = np.zeros(batch) if constant is None else np.broadcast_to(np.asarray(constant, dtype=np.float64), batch)
    diag = np.diagonal(gram, axis1=-2, axis2=-1)
    scale = np.maximum(np.abs(c), diag.max(axis=-1)) + np.abs(linear).max(axis=-1)
    scale = np.where(scale > 0, scale, 1.0)

    best_w = np.zeros(batch + (m,))
    best_f = np.full(batch, np.inf)
    for size in range(1, m + 1):
        for support in combinations(range(m), size):
            w, ok = _face_minimiser(gram, linear, support, scale)
            f = _objective(gram, linear, c, w, support)
            better = ok & (f < best_f - TIE_TOL * scale)
            best_f = np.where(better, f, best_f)
            best_w = np.where(better[..., None], w, best_w)
    return best_w, best_f


def squared_norm(w: np.ndarray) -> np.ndarray:
    """(...) |w|^2 of (..., m) rows, summed left to right (as the compiled set costs do)."""
    out = w[..., 0] * w[..., 0]
    for i in range(1, w.shape[-1]):
        out = out + w[..., i] * w[..., i]
    return out


def compiled_set_costs(set_size: int):
    """``f(gram, linear, constant, subsets, purity_weight, threads=1, transitions=None) -> (misfit, purity)``:
    every sample's ``simplex_lstsq`` over every candidate set, compiled (the numpy path's
    bits), or None where it does not apply (not built, set size above 3).

    gram (S, K, K), linear (S, K), constant (S,); subsets (L, m); misfit (S, L) the
    minimum (>= 0), purity (S, L) purity_weight x (1 - |w*|^2) of the minimiser.
    transitions : optional (moments (S, K, 3, 3), T (S, 3, 3), levers (S, K, 3), cost):
    each set's form reduced first (``transitions.reduce_forms``, the same bits).
    """
    _simplex_kernel = kernels.get("_simplex_kernel")  # (the compiled _simplex_kernel.c; None: numpy, the same bits)
    if _simplex_kernel is None or not 1 <= set_size <= 3:
        return None

    def run(gram, linear, constant, subsets, purity_weight, threads=1, transitions=None):
        n_samples, n_labels = len(constant), len(subsets)
        misfit, purity = np.empty((n_samples, n_labels)), np.empty((n_samples, n_labels))
        gram, linear = np.ascontiguousarray(gram, dtype=np.float64), np.ascontiguousarray(linear, dtype=np.float64)
        constant, subsets = np.ascontiguousarray(constant, dtype=np.float64), np.ascontiguousarray(subsets, dtype=np.int64)
        if transitions is not None:
            mom, tm, lev, cost = transitions
            mom, tm, lev = (np.ascontiguousarray(a, dtype=np.float64) for a in (mom, tm, lev))

        def part(a, b):
            args = (
                gram[a:b],
                linear[a:b],
                constant[a:b],
                subsets,
                set_size,
                misfit[a:b],
                purity[a:b],
                FEASIBILITY_TOL,
                SINGULAR_TOL,
                TIE_TOL,
                float(purity_weight),
            )
            if transitions is None:
                _simplex_kernel.costs(*args)
            else:
                _simplex_kernel.transition_costs(*args, mom[a:b], tm[a:b], lev[a:b], float(cost), DEGENERATE_PLANE)

        # each sample's costs are its own: any split gives the same bits (the kernel releases the GIL)
        parts = max(1, min(int(threads), n_samples * n_labels // _PROBLEMS_PER_THREAD))
        if not (n_samples and n_labels):
            pass  # nothing to fill (the kernel refuses empty inputs)
        elif parts == 1:
            part(0, n_samples)
        else:
            bounds = np.linspace(0, n_samples, parts + 1).astype(int)
            with ThreadPoolExecutor(parts, thread_name_prefix="blendsynth-unary") as pool:
                for fut in [pool.submit(part, a, b) for a, b in zip(bounds[:-1], bounds[1:])]:
                    fut.result()
        return misfit, purity

    return run


def _objective(gram, linear, constant, w, support):
    """f(w) for w supported on ``support`` (explicit sums: the batch is large, m is tiny)."""
    f = np.array(constant, dtype=np.float64, copy=True)
    for i in support:
        wi = w[..., i]
        f -= 2.0 * linear[..., i] * wi
        f += gram[..., i, i] * wi * wi
        for j in support:
            if j > i:
                f += 2.0 * gram[..., i, j] * wi * w[..., j]
    return f


def _face_minimiser(gram, linear, support, scale):
    """Minimiser of f on the affine hull of a face, and whether it lies in the face."""
    m = gram.shape[-1]
    batch = gram.shape[:-2]
    s0, rest = support[0], list(support[1:])
    w = np.zeros(batch + (m,))
    if not rest:
        w[..., s0] = 1.0
        return w, np.ones(batch, dtype=bool)
    # w = e_s0 + sum_a t_a (e_a - e_s0):  H t = -g
    g00 = gram[..., s0, s0]
    ga0 = gram[..., rest, s0]
    h = gram[..., rest, :][..., :, rest] - ga0[..., :, None] - ga0[..., None, :] + g00[..., None, None]
    g = ga0 - g00[..., None] - linear[..., rest] + linear[..., s0, None]
    r = len(rest)
    if r == 1:
        det = h[..., 0, 0]
        ok = det > SINGULAR_TOL * scale
        t = (-g[..., 0] / np.where(ok, det, 1.0))[..., None]
    elif r == 2:
        a, bb, d = h[..., 0, 0], h[..., 0, 1], h[..., 1, 1]
        det = a * d - bb * bb
        ok = det > SINGULAR_TOL * scale * scale
        inv = 1.0 / np.where(ok, det, 1.0)
        t = np.stack([(-d * g[..., 0] + bb * g[..., 1]) * inv, (bb * g[..., 0] - a * g[..., 1]) * inv], axis=-1)
    else:
        det = np.linalg.det(h)
        ok = det > SINGULAR_TOL * scale**r
        safe = np.where(ok[..., None, None], h, np.eye(r))
        t = np.linalg.solve(safe, -g[..., None])[..., 0]
    w[..., rest] = t
    w[..., s0] = 1.0 - t.sum(axis=-1)
    ok &= np.all(w[..., list(support)] >= -FEASIBILITY_TOL, axis=-1)
    w = np.clip(w, 0.0, None)
    total = w.sum(axis=-1, keepdims=True)
    w /= np.where(total > 0, total, 1.0)
    return w, ok


def project_rows_to_simplex(rows: np.ndarray) -> np.ndarray:
    """Euclidean projection of every row of ``rows`` (n, K) onto the simplex."""
    rows = np.asarray(rows, dtype=np.float64)
    k = rows.shape[1]
    u = -np.sort(-rows, axis=1)
    css = np.cumsum(u, axis=1) - 1.0
    idx = np.arange(1, k + 1)
    cond = u - css / idx > 0
    rho = k - 1 - np.argmax(cond[:, ::-1], axis=1)
    theta = css[np.arange(len(rows)), rho] / (rho + 1)
    return np.maximum(rows - theta[:, None], 0.0)
