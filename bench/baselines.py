"""What a TD would do without blendsynth: the baselines of the quality benchmark.

numpy/scipy only. Each returns (neutral (n, 3), {expression: offsets (n, 3)},
{expression/inbetween: offsets}) for the same inputs blendsynth gets.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from blendsynth.geometry.descriptors import (
    aggregate_gram,
    aggregate_target,
    cotangent_laplacian,
    descriptor_bases,
    region_operators,
    target_terms,
)
from blendsynth.geometry.integrate import Integrator
from blendsynth.geometry.simplex import simplex_lstsq
from blendsynth.geometry.sparse_solve import SPDFactor


def _uniform_terms(chars, target):
    """The sculpt's uniform Laplacian terms (the paper's descriptor), as the composition makes them."""
    return target_terms(descriptor_bases("uniform", chars.neutrals, chars.topology), target, chars.topology)


def nearest_character(chars, target) -> int:
    """The character whose uniform Laplacian coordinates are closest to the sculpt's."""
    t = _uniform_terms(chars, target)[0]
    err = [np.linalg.norm(t.features[k] - t.target) for k in range(chars.n_characters)]
    return int(np.argmin(err))


def global_weights(chars, target) -> np.ndarray:
    """One convex weight vector for the whole face: constrained LS on the Laplacians."""
    terms = _uniform_terms(chars, target)
    n = chars.topology.n_points
    gram = linear = constant = 0.0  # the one form of the whole face: every vertex's summed with weight 1 / n
    for term, op in zip(terms, region_operators(terms, sp.csr_matrix(np.full((1, n), 1.0 / n)))):
        lin, const = aggregate_target(term, op)
        gram, linear, constant = gram + term.weight * aggregate_gram(term, op), linear + term.weight * lin, constant + term.weight * const
    if chars.n_characters <= EXACT_SIMPLEX_CHARACTERS:
        w, _ = simplex_lstsq(gram, linear, constant)
        return w[0]
    return _simplex_qp(gram[0], linear[0])


#: simplex_lstsq tries every face of the simplex (2^K): past this many characters a QP solver instead
EXACT_SIMPLEX_CHARACTERS = 12


def _simplex_qp(g: np.ndarray, b: np.ndarray) -> np.ndarray:
    """argmin w^T G w - 2 b^T w over the simplex (a studio library's global blend), by SLSQP."""
    from scipy.optimize import minimize

    k = len(b)
    res = minimize(
        lambda w: w @ g @ w - 2 * b @ w,
        np.full(k, 1.0 / k),
        jac=lambda w: 2 * (g @ w - b),
        method="SLSQP",
        bounds=[(0.0, 1.0)] * k,
        constraints=[{"type": "eq", "fun": lambda w: w.sum() - 1.0, "jac": lambda w: np.ones(k)}],
        options={"maxiter": 500, "ftol": 1e-14},
    )
    w = np.clip(res.x, 0.0, None)
    return w / w.sum()


def integrate_like_target(topology, edge_vectors, target):
    integ = Integrator(topology, 0.0)
    return integ.solve(edge_vectors, means=integ.component_means(target))


def global_blend_neutral(chars, target, w):
    d = chars.topology.incidence
    edges = sum(wk * (d @ c) for wk, c in zip(w, chars.neutrals))
    return integrate_like_target(chars.topology, edges, target)


def position_blend_neutral(chars, target, weights):
    """Direct per-vertex blend of positions (what the paper warns against), moved onto the sculpt."""
    out = np.einsum("nk,knc->nc", weights, chars.neutrals)
    integ = Integrator(chars.topology, 0.0)
    return out + (integ.component_means(target) - integ.component_means(out))[chars.topology.component]


class DeformationTransfer:
    """Sumner & Popovic 2004, in its Poisson form (Botsch et al. 2006).

    The source's per-triangle deformation gradients Q_t = V1 V0^-1 (with the
    fourth, normal-offset vertex of Sumner) are imposed on the target's
    triangles: min sum_t a_t || grad_t x - Q_t P_t ||^2, i.e. L x = div, with
    L the target's cotangent Laplacian; each component is then moved so its
    mean offset is the source's. Polygons use their fan triangulations.
    """

    def __init__(self, topology, source_neutral, target_neutral):
        self.topology = topology
        tris, tw = topology.triangles()
        self.tris, self.tw = tris, tw
        self.src0 = source_neutral
        self.tgt0 = target_neutral
        p = target_neutral[tris]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        nrm = np.cross(e1, e2)
        area2 = np.linalg.norm(nrm, axis=1)
        ok = area2 > 1e-14 * max(area2.max(), 1e-300)
        self.ok = ok
        # gradients of the hat functions on each target triangle (in-plane 3-vectors)
        nhat = nrm / np.where(ok, area2, 1.0)[:, None]
        g1 = np.cross(nhat, p[:, 0] - p[:, 2]) / np.where(ok, area2, 1.0)[:, None]
        g2 = np.cross(nhat, p[:, 1] - p[:, 0]) / np.where(ok, area2, 1.0)[:, None]
        g0 = -(g1 + g2)
        self.grads = np.stack([g0, g1, g2], axis=1)  # (T, 3 corners, 3)
        self.area = 0.5 * area2 * tw * ok
        self.proj = np.eye(3) - nhat[:, :, None] * nhat[:, None, :]
        lap = cotangent_laplacian(target_neutral, topology)
        comp = topology.component
        anchors = np.unique(comp, return_index=True)[1]
        free = np.ones(topology.n_points, dtype=bool)
        free[anchors] = False
        self.free = np.flatnonzero(free)
        eps = 1e-9 * abs(lap.diagonal()).mean()
        self.factor = SPDFactor(lap[self.free][:, self.free] + eps * sp.identity(len(self.free)))
        self.integ = Integrator(topology, 0.0)
        self.v0inv = np.linalg.inv(self._frame(source_neutral))

    def _frame(self, pts):
        p = pts[self.tris]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        n = np.cross(e1, e2)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = n / np.sqrt(np.maximum(length, 1e-300))
        frame = np.stack([e1, e2, n], axis=2)  # columns
        frame[~self.ok] = np.eye(3)
        return frame

    def transfer(self, source_offsets):
        q = self._frame(self.src0 + source_offsets) @ self.v0inv  # (T, 3, 3)
        qp = q @ self.proj
        n = self.topology.n_points
        rhs = np.zeros((n, 3))
        for c in range(3):
            contrib = self.area[:, None] * np.einsum("tij,tj->ti", qp, self.grads[:, c])
            for d in range(3):
                rhs[:, d] += np.bincount(self.tris[:, c], contrib[:, d], n)
        # L (cotangent, positive semidefinite) x = -div  (sign: grad^T M grad = L)
        x = np.zeros((n, 3))
        x[self.free] = self.factor.solve(rhs[self.free])
        offsets = x - self.tgt0
        shift = self.integ.component_means(source_offsets) - self.integ.component_means(offsets)
        return offsets + shift[self.topology.component]
