"""Mixes that change across a sample: the composition's transition term.

A face made by painting masks between training characters that share one
frame is, vertex by vertex, a blend of their positions, ``x(i) = sum_k
w_k(i) x_k(i)``. Where the mix changes, its edge vectors are *not* the blend
of the characters' edges (the paper's model, eq. 3): an edge (i, j) gains
``sum_k (w_k(j) - w_k(i)) * (x_k(i) + x_k(j)) / 2``. Over one sample, with
the mix changing linearly (gradients g_k, sum_k g_k = 0) and X_k the
position of character k at the sample, that term is ``A e`` for the
target's own edge e, with

    A = sum_k X_k g_k^T:  a 3x3 map whose columns lie in the span of the
    set's position differences X_k - X_last (projector Pi; zero for one character).

The composition lets each sample's fit use such an A, at the cost
``cost * tau * |A|_F^2`` (tau = the sample's target edge energy per
coordinate, so ``cost`` is dimensionless and inf is the paper's model).
With the sample's moments (edges term, region weights a, term weight
included)

    M_k = sum a F_k t^T,   T = sum a t t^T,   T' = T + tau I,

minimising over A in closed form leaves a quadratic form in w again:

    f_S(w) = f(w) - tr(Pi Y(w) T'^-1 Y(w)^T),   Y(w) = sum_k w_k M_k - T,

that is, per (sample, set) ``G_kl - tr(Pi M_k T'^-1 M_l^T)``,
``b_k - tr(Pi M_k T'^-1 T)`` and ``c - tr(Pi T T'^-1 T)``: the same simplex
least squares as before, on reduced forms (still PSD: a minimum over A of a
PSD form). ``reduce_forms`` does exactly the operations of
``_simplex_kernel.transition_costs``, in the same order, so the compiled and
numpy unary costs are the same bits.

The lever X_k is absolute: the term assumes the characters share one frame
(as a library's heads do). A translation of every character together changes
nothing; moving one alone changes its lever (``frame.frame_spread``, the check the position term shares).

The fitted map of each sample's chosen set (``transition_maps``) is what the
neutral adds with ``--neutral-transitions`` (``transition_divergence``): the
cross term that the blend of the characters' edges leaves out.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def moments(
    features: np.ndarray, target: np.ndarray, op: sp.csr_matrix, weight: float, rows: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(R, K, 3, 3) ``M_k`` and (R, 3, 3) ``T`` of every region (see the module docstring).

    features : (K, m, 3) the characters' edge vectors; target : (m, 3) the target's;
    op : (R, m) sites to regions (CSR); weight : the term's factor.
    rows : only these regions, sorted (their values are the same bits as in the whole computation).
    """
    k = features.shape[0]
    if rows is not None and len(rows) < op.shape[0]:
        op = op[rows]
        sites = np.unique(op.indices)
        op = op[:, sites]
        features, target = features[:, sites], target[sites]
    out = np.empty((op.shape[0], 3, 3, k))
    t_mom = np.empty((op.shape[0], 3, 3))
    for c in range(3):
        fc = np.ascontiguousarray(features[:, :, c].T)  # (m, K)
        for d in range(3):
            out[:, c, d] = op @ (fc * target[:, d : d + 1])
            t_mom[:, c, d] = op @ (target[:, c] * target[:, d])
    return np.ascontiguousarray(out.transpose(0, 3, 1, 2)) * weight, t_mom * weight


def regions_touched(op: sp.csc_matrix, sites: np.ndarray) -> np.ndarray:
    """The regions (rows of ``op``, CSC) that read any of these sites (a bool mask over its columns)."""
    return np.unique(op[:, np.flatnonzero(sites)].indices)


def levers(neutrals: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """(S, K, 3) each character's position at each sample (its seed vertex)."""
    return np.ascontiguousarray(neutrals[:, seeds].transpose(1, 0, 2))


def _product(a, b):
    """3x3 product of nested lists of arrays, each entry summed left to right."""
    return [[(a[c][0] * b[0][e] + a[c][1] * b[1][e]) + a[c][2] * b[2][e] for e in range(3)] for c in range(3)]


def _frobenius(a, b):
    """sum_cd a[c][d] * b[c][d], rows first, left to right."""
    total = a[0][0] * b[0][0]
    for c in range(3):
        for d in range(3):
            if c or d:
                total = total + a[c][d] * b[c][d]
    return total


def _projector(x: np.ndarray):
    """Pi of each row's position differences (x: (B, s, 3)) as a 3x3 nested list, or None (s = 1)."""
    s = x.shape[1]
    if s == 1:
        return None

    def dot(u, v):
        return (u[0] * v[0] + u[1] * v[1]) + u[2] * v[2]

    def rank_one(u, n):
        inv = np.where(n > 0, 1.0 / np.where(n > 0, n, 1.0), 0.0)
        return [[(u[c] * u[d]) * inv for d in range(3)] for c in range(3)]

    d1 = [x[:, 0, c] - x[:, s - 1, c] for c in range(3)]
    n11 = dot(d1, d1)
    if s == 2:
        return rank_one(d1, n11)
    if s > 3:  # (no compiled path for these sets) the projector onto the differences' span, by SVD
        diffs = (x[:, :-1] - x[:, -1:]).transpose(0, 2, 1)  # (B, 3, s-1)
        basis, sv, _ = np.linalg.svd(diffs, full_matrices=False)
        keep = sv > np.sqrt(DEGENERATE_PLANE) * sv[:, :1]
        pi = np.einsum("bcr,bdr->bcd", basis * keep[:, None, :], basis)
        return [[pi[:, c, d] for d in range(3)] for c in range(3)]
    d2 = [x[:, 1, c] - x[:, 2, c] for c in range(3)]
    n12, n22 = dot(d1, d2), dot(d2, d2)
    det = n11 * n22 - n12 * n12
    full = det > DEGENERATE_PLANE * (n11 * n22)
    inv = 1.0 / np.where(full, det, 1.0)
    longer = n11 >= n22
    u = [np.where(longer, d1[c], d2[c]) for c in range(3)]
    one = rank_one(u, np.where(longer, n11, n22))
    return [
        [
            np.where(full, (((n22 * (d1[c] * d1[d]) - n12 * (d1[c] * d2[d] + d2[c] * d1[d])) + n11 * (d2[c] * d2[d])) * inv), one[c][d])
            for d in range(3)
        ]
        for c in range(3)
    ]


def transition_maps(m_k: np.ndarray, t: np.ndarray, x: np.ndarray, w: np.ndarray, cost: float) -> np.ndarray:
    """(B, 3, 3) the minimising map A of each (sample, set) at weights w: ``A = -Pi Y T'^-1``,
    ``Y = sum_k w_k M_k - T`` (the fitted edges are ``sum_k w_k F_k + A t``).

    m_k (B, s, 3, 3), t (B, 3, 3), x (B, s, 3), w (B, s); cost > 0, finite.
    """
    pi = _projector(x)
    if pi is None:
        return np.zeros((len(t), 3, 3))
    pi = np.array([[pi[c][d] for d in range(3)] for c in range(3)]).transpose(2, 0, 1)
    trace = np.trace(t, axis1=1, axis2=2)
    live = trace > 0
    tp = t + ((cost * trace) / 3.0)[:, None, None] * np.eye(3)
    tp[~live] = np.eye(3)
    y = np.einsum("bk,bkcd->bcd", w, m_k) - t
    out = -pi @ y @ np.linalg.inv(tp)
    out[~live] = 0.0
    return out


def transition_divergence(topology, region: np.ndarray, maps: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 3) ``D^T e`` of the edges the fitted transitions add to a neutral: on each edge (i, j),
    the mean of its endpoints' samples' maps times the points' own edge vector (the
    convention of ``shape_blend.blend``'s right-hand side).

    region : (n,) each vertex's sample; maps : (S, 3, 3); points : (n, 3) (the sculpt)
    """
    e = topology.edges
    i, j = e[:, 0], e[:, 1]
    a = 0.5 * (maps[region[i]] + maps[region[j]])
    extra = np.einsum("mcd,md->mc", a, points[j] - points[i])
    n = topology.n_points
    return np.stack([np.bincount(j, extra[:, c], n) - np.bincount(i, extra[:, c], n) for c in range(3)], axis=1)


#: Two position differences span a plane only if sin^2 of their angle exceeds this;
#: otherwise the longer one spans a line.
DEGENERATE_PLANE = 1e-12


def reduce_forms(
    gram: np.ndarray, linear: np.ndarray, constant: np.ndarray, m_k: np.ndarray, t: np.ndarray, x: np.ndarray, cost: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reduced forms of a batch of (sample, set) problems (see the module docstring).

    gram (B, s, s), linear (B, s), constant (B,): the plain forms over the set;
    m_k (B, s, 3, 3), t (B, 3, 3), x (B, s, 3): the set's moments and levers; cost > 0, finite.
    Returns new arrays (gram exactly symmetric).
    """
    s = gram.shape[-1]
    gram, linear, constant = gram.copy(), linear.copy(), np.array(constant, dtype=np.float64, copy=True)
    pi = _projector(x)
    if pi is None:
        return gram, linear, constant
    tm = [[t[:, c, d] for d in range(3)] for c in range(3)]
    trace = (tm[0][0] + tm[1][1]) + tm[2][2]
    live = trace > 0
    tau = (cost * trace) / 3.0
    a, b, c_, d, e, f = tm[0][0] + tau, tm[0][1], tm[0][2], tm[1][1] + tau, tm[1][2], tm[2][2] + tau
    c00 = d * f - e * e
    c01 = c_ * e - b * f
    c02 = b * e - c_ * d
    c11 = a * f - c_ * c_
    c12 = b * c_ - a * e
    c22 = a * d - b * b
    det = (a * c00 + b * c01) + c_ * c02
    det = np.where(live, det, 1.0)
    zero = np.zeros_like(det)
    ti = [[np.where(live, v / det, zero) for v in row] for row in ((c00, c01, c02), (c01, c11, c12), (c02, c12, c22))]
    mats = [[[m_k[:, i, p, q] for q in range(3)] for p in range(3)] for i in range(s)]
    p_k = [_product(pi, _product(mk, ti)) for mk in mats]  # Pi (M_k T'^-1): M_k T'^-1 is the sample's, whatever the set
    for i in range(s):
        for j in range(i, s):
            v = gram[:, i, j] - _frobenius(p_k[i], mats[j])
            gram[:, i, j] = v
            gram[:, j, i] = v
        linear[:, i] = linear[:, i] - _frobenius(p_k[i], tm)
    constant[...] = constant - _frobenius(_product(pi, _product(tm, ti)), tm)
    return gram, linear, constant
