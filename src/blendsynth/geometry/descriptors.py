"""Translation-invariant local descriptors as per-vertex quadratic forms.

The composition step asks, at every vertex i, which convex weights w make the
training characters' local shape reproduce the target's:

    Q_i(w) = sum_m A[i, m] * || sum_k w_k F_k[m] - F_target[m] ||^2

where each descriptor *term* has "sites" m (vertices for Laplacian
coordinates, edges for the 1-ring edge vectors), per-character 3-vectors
``F_k[m]`` and a sparse site-to-vertex matrix ``A`` (n, m). Q_i is a quadratic
form ``w^T G_i w - 2 b_i^T w + c_i``; sums of them over a region are the same
kind of form, which is what makes resampling and candidate sets cheap.

Kinds (``DESCRIPTORS``):
- ``uniform``: the paper's graph Laplacian, x_i minus the mean of its neighbours;
- ``cotangent``: the cotangent Laplacian of each character's own geometry
  (polygons averaged over their fan triangulations, see ``Topology.triangles``);
- ``edges``: the 1-ring edge vectors x_j - x_i (both endpoints of an edge see it);
- ``edges+uniform``, ``edges+cotangent``: both terms, each normalised by its
  mean energy over the training characters so neither dominates by units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from . import shape_blend
from .topology import Topology

DESCRIPTORS = ("edges", "uniform", "cotangent", "edges+uniform", "edges+cotangent")

#: Triangles whose doubled area is below this fraction of their squared longest
#: edge are degenerate: their cotangents are meaningless and they are skipped.
DEGENERATE_TRIANGLE_RATIO = 1e-12

#: Bytes of temporaries per chunk of sites when forming Gram matrices: small
#: blocks are reused by the allocator instead of page-faulting fresh memory
#: (decision 018 has the measurement).
_CHUNK_BYTES = 4_000_000


def uniform_laplacian(topology: Topology) -> sp.csr_matrix:
    """(n, n) graph Laplacian D^T D: symmetric, rows sum to zero, PSD."""
    return topology.graph_laplacian


def cotangent_laplacian(points: np.ndarray, topology: Topology) -> sp.csr_matrix:
    """(n, n) cotangent Laplacian L with ``L[i, j] = -(cot a + cot b) / 2``.

    Polygons are averaged over their fan triangulations; degenerate triangles
    are skipped. L is symmetric, its rows sum to zero and it is PSD (it is the
    stiffness matrix of linear finite elements, whatever the triangle angles).

    points : (n, 3) float array
    """
    tris, tw = topology.triangles()
    n = topology.n_points
    if len(tris) == 0:
        return sp.csr_matrix((n, n))
    p = np.asarray(points, dtype=np.float64)[tris]  # (T, 3 corners, 3)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    for c in range(3):
        i, j = (c + 1) % 3, (c + 2) % 3  # the edge opposite corner c
        u = p[:, i] - p[:, c]
        v = p[:, j] - p[:, c]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        dot = np.einsum("ij,ij->i", u, v)
        longest = np.maximum(np.einsum("ij,ij->i", u, u), np.einsum("ij,ij->i", v, v))
        ok = cross > DEGENERATE_TRIANGLE_RATIO * np.maximum(longest, np.finfo(float).tiny)
        cot = np.where(ok, dot / np.where(ok, cross, 1.0), 0.0)
        w = 0.5 * cot * tw
        rows += [tris[:, i], tris[:, j]]
        cols += [tris[:, j], tris[:, i]]
        vals += [-w, -w]
    off = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    diag = -np.asarray(off.sum(axis=1)).ravel()
    return (off + sp.diags(diag)).tocsr()


@dataclass(frozen=True)
class DescriptorTerm:
    """One term of the per-vertex quadratic form (see the module docstring).

    features : (K, m, 3) per character and site
    target : (m, 3)
    sites_to_vertices : (n, m) sparse, non-negative
    weight : float, the term's factor in the sum
    """

    features: np.ndarray
    target: np.ndarray
    sites_to_vertices: sp.csr_matrix
    weight: float

    def constant_per_vertex(self) -> np.ndarray:
        """(n,) the target's own energy ``c_i`` of this term (unweighted)."""
        return self.sites_to_vertices @ np.einsum("mc,mc->m", self.target, self.target)


@dataclass(frozen=True)
class QuadraticForms:
    """A batch of quadratic forms ``w^T G w - 2 b^T w + c``.

    gram : (B, K, K), linear : (B, K), constant : (B,)
    """

    gram: np.ndarray
    linear: np.ndarray
    constant: np.ndarray


@dataclass(frozen=True)
class DescriptorBasis:
    """The target-independent half of one descriptor term: the characters' features.

    part : "edges", "uniform" or "cotangent"
    features : (K, m, 3) per character and site
    sites_to_vertices : (n, m) sparse, non-negative
    operator : (m, n) sparse, the part's linear map from points to site values
        (None for cotangent, whose operator depends on the points themselves)
    """

    part: str
    features: np.ndarray
    sites_to_vertices: sp.csr_matrix
    operator: sp.csr_matrix | None

    @property
    def scale(self) -> float:
        """The characters' mean detail energy per vertex (the unit of this term's costs)."""
        return float(np.mean([(self.sites_to_vertices @ np.einsum("mc,mc->m", f, f)).mean() for f in self.features]))

    def target_features(self, target: np.ndarray, topology: Topology) -> np.ndarray:
        if self.operator is not None:
            return self.operator @ target
        return cotangent_laplacian(target, topology) @ target


def _per_character(feature, characters: np.ndarray, sites: int) -> np.ndarray:
    """(K, sites, 3) ``feature(c)`` of every character, written into one array (a stack of
    K temporaries costs twice the memory, and the page faults of the second copy cost time
    at 100k points and 20 characters: decision 018)."""
    out = np.empty((len(characters), sites, 3))
    for k, c in enumerate(characters):
        out[k] = feature(c)
    return out


def descriptor_bases(kind: str, characters: np.ndarray, topology: Topology) -> list[DescriptorBasis]:
    """The characters' side of descriptor ``kind`` (computed once per training set)."""
    if kind not in DESCRIPTORS:
        raise ValueError(f"descriptor kind must be one of {DESCRIPTORS}, got {kind!r}")
    bases = []
    for part in kind.split("+"):
        if part == "edges":
            d = topology.incidence.tocsr()
            bases.append(DescriptorBasis(part, _per_character(lambda c, d=d: d @ c, characters, d.shape[0]), abs(d).T.tocsr(), d))
        elif part == "uniform":
            deg = topology.degree.astype(np.float64)
            inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
            mean_nb = sp.diags(inv) @ topology.adjacency
            op = (sp.identity(topology.n_points) - mean_nb).tocsr()
            op = op.multiply((deg > 0)[:, None]).tocsr()  # isolated vertices: no descriptor
            bases.append(
                DescriptorBasis(
                    part, _per_character(lambda c, op=op: op @ c, characters, op.shape[0]), sp.identity(topology.n_points, format="csr"), op
                )
            )
        else:  # cotangent
            feats = _per_character(lambda c: cotangent_laplacian(c, topology) @ c, characters, topology.n_points)
            bases.append(DescriptorBasis(part, feats, sp.identity(topology.n_points, format="csr"), None))
    return bases


def target_terms(
    bases: list[DescriptorBasis], target: np.ndarray, topology: Topology, scales: list[float] | None = None
) -> list[DescriptorTerm]:
    """The terms for one target over precomputed bases, each normalised so the
    training characters' mean energy is 1: costs are dimensionless (scaling every
    input by a constant changes none) and, unlike a normalisation by the target,
    editing one part of the sculpt leaves every other part's costs exactly as
    they were (what lets a session re-solve only what an edit touched).

    scales : the bases' ``scale`` (computed once by a caller that keeps them)
    """
    terms = []
    for i, b in enumerate(bases):
        tgt = b.target_features(target, topology)
        term = DescriptorTerm(b.features, tgt, b.sites_to_vertices, 1.0)
        own = float(term.constant_per_vertex().mean())
        if not np.isfinite(own) or own <= 0.0:
            raise InputError(f"the target has no {b.part} detail to match (it is flat or collapsed to a point)")
        scale = b.scale if scales is None else scales[i]
        if not np.isfinite(scale) or scale <= 0.0:
            raise InputError(f"the training characters have no {b.part} detail (they are flat or collapsed to a point)")
        terms.append(DescriptorTerm(b.features, tgt, b.sites_to_vertices, 1.0 / scale))
    return terms


def region_operators(terms, regions: sp.csr_matrix) -> list[sp.csc_matrix]:
    """Per term, the (R, m) map from its sites to the regions (unweighted)."""
    return [(regions @ t.sites_to_vertices).tocsc() for t in terms]


def aggregate_gram(term, op: sp.csc_matrix) -> np.ndarray:
    """(R, K, K) unweighted sum over each region of the term's Gram matrices F^T F
    (depends on the characters only: a session computes it once)."""
    k, m = term.features.shape[:2]
    gram = np.zeros((op.shape[0], k * k))
    chunk = max(1, _CHUNK_BYTES // (8 * k * k))
    for s in range(0, m, chunk):
        f = np.ascontiguousarray(term.features[:, s : s + chunk].transpose(1, 0, 2))  # (sites, K, 3)
        gram += op[:, s : s + chunk] @ np.matmul(f, f.transpose(0, 2, 1)).reshape(-1, k * k)
    return gram.reshape(-1, k, k)


def aggregate_target(term: DescriptorTerm, op: sp.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    """(R, K) and (R,) unweighted sums over each region of F^T t and |t|^2."""
    linear = op @ np.einsum("kmc,mc->mk", term.features, term.target, optimize=False)
    return linear, op @ np.einsum("mc,mc->m", term.target, term.target)


def vertex_residuals(terms: list[DescriptorTerm], weights: np.ndarray) -> np.ndarray:
    """(n,) Q_i(W_i): each vertex's descriptor misfit with its own weight row.

    weights : (n, K) convex rows. Compiled in ``_shape_kernel.c`` (same bits:
    the blend summed k = 0, 1, ..., |r|^2 as (x^2 + y^2) + z^2, each chunk's
    sums from zero).
    """
    n = weights.shape[0]
    out = np.zeros(n)
    k = weights.shape[1]
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    kernel = shape_blend.kernel()
    chunk = max(1, _CHUNK_BYTES // (8 * 3 * k))
    for term in terms:
        a = term.sites_to_vertices.tocoo()
        rows, cols = a.row.astype(np.int64), a.col.astype(np.int64)
        vals = np.ascontiguousarray(a.data, dtype=np.float64)
        if kernel is not None and a.nnz:
            kernel.misfit(
                np.ascontiguousarray(term.features, dtype=np.float64),
                np.ascontiguousarray(term.target, dtype=np.float64),
                rows,
                cols,
                vals,
                weights,
                float(term.weight),
                out,
                chunk,
            )
            continue
        for s in range(0, a.nnz, chunk):
            r_, c_, v_ = rows[s : s + chunk], cols[s : s + chunk], vals[s : s + chunk]
            wr = weights[r_]
            f = term.features[:, c_]  # (K, e, 3)
            blend = f[0] * wr[:, 0, None]
            for q in range(1, k):
                blend += f[q] * wr[:, q, None]
            r = blend - term.target[c_]
            rr = r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]
            rr += r[:, 2] * r[:, 2]
            out += np.bincount(r_, weights=(term.weight * v_) * rr, minlength=n)
    return out
