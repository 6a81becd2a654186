"""Mirror symmetry of a mesh, and making a composition and a shape symmetric.

``mirror_map`` pairs every vertex with its mirror image across the plane
through the points' centroid normal to an axis: the nearest vertex to its
reflection, accepted only if the pairing is an involution (m(m(i)) = i), maps
every edge to an edge (a symmetry of the topology, not only of the
positions) and no pair is further apart than ``tolerance`` times the
bounding-box diagonal (small asymmetries of a sculpt are fine; a mesh that
is not symmetric is refused with the first vertex that has no mirror).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .topology import Topology

AXES = {"x": 0, "y": 1, "z": 2}
#: A vertex's reflection may land this far (x the bounding-box diagonal) from its mirror.
MIRROR_TOLERANCE = 0.01


@dataclass(frozen=True)
class Mirror:
    """Vertex i <-> ``pairs[i]`` across the plane normal to ``axis`` (0, 1, 2)."""

    pairs: np.ndarray
    axis: int

    def reflect_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Vectors (..., 3) reflected (the axis component negated)."""
        out = np.array(vectors, dtype=np.float64, copy=True)
        out[..., self.axis] *= -1.0
        return out

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """Points (n, 3) reflected across their own mirror plane (through their centroid
        along the axis), each moved to its mirror vertex: a symmetric shape is unchanged."""
        centre = float(np.asarray(points)[:, self.axis].mean())
        out = self.reflect_vectors(points)[self.pairs]
        out[:, self.axis] += 2.0 * centre
        return out

    def symmetrize(self, points: np.ndarray) -> np.ndarray:
        """The symmetric part of a shape: the mean of it and its reflection (exactly symmetric)."""
        sym = 0.5 * (np.asarray(points, dtype=np.float64) + self.reflect(points))
        return 0.5 * (sym + self.reflect(sym))  # rounding removed: sym[m] is exactly sym's reflection


def mirror_map(points: np.ndarray, topology: Topology, axis: str, tolerance: float = MIRROR_TOLERANCE,
               what: str = "the sculpt") -> Mirror:
    """The mirror pairing of ``points``' vertices across the plane normal to ``axis`` ("x", "y" or "z")."""
    from scipy.spatial import cKDTree

    if axis not in AXES:
        raise InputError(f"symmetry axis must be one of {', '.join(AXES)}, got {axis!r}")
    a = AXES[axis]
    points = np.asarray(points, dtype=np.float64)
    diag = float(np.linalg.norm(np.ptp(points, axis=0))) or 1.0
    reflected = points.copy()
    reflected[:, a] = 2.0 * points[:, a].mean() - points[:, a]
    k = min(4, len(points))
    dist, near = cKDTree(points).query(reflected, k=k)
    dist, near = dist.reshape(len(points), k), near.reshape(len(points), k)
    pairs = near[:, 0].copy()
    # coincident vertices (the two lips of a slit, seams) are told apart by their neighbours:
    # the candidate whose 1-ring holds the mirrors of this vertex's neighbours wins
    tied = np.flatnonzero(dist[:, 1] <= dist[:, 0] + 1e-9 * diag) if k > 1 else np.array([], dtype=np.int64)
    if tied.size:
        adj = topology.adjacency.tocsr()
        ring = lambda v: adj.indices[adj.indptr[v]:adj.indptr[v + 1]]  # noqa: E731
        for _ in range(4):  # tied neighbours settle each other in a few passes
            before = pairs[tied].copy()
            for i in tied.tolist():
                mirrored = set(pairs[ring(i)].tolist())
                cands = near[i][dist[i] <= dist[i, 0] + 1e-9 * diag]
                score = [len(mirrored & set(ring(j).tolist())) for j in cands.tolist()]
                pairs[i] = cands[int(np.argmax(score))]
            if np.array_equal(before, pairs[tied]):
                break
    dist = dist[:, 0]
    worst = int(np.argmax(dist))
    if dist[worst] > tolerance * diag:
        raise InputError(
            f"{what} is not symmetric across {axis} within {tolerance * 100:g}% of its size: vertex {worst} at "
            f"({points[worst, 0]:.4g}, {points[worst, 1]:.4g}, {points[worst, 2]:.4g}) has no mirror (the nearest is "
            f"{dist[worst] / diag * 100:.2g}% away); use a symmetric sculpt, another axis, or leave out --symmetry"
        )
    bad = np.flatnonzero(pairs[pairs] != np.arange(len(pairs)))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{what}'s mirror across {axis} is ambiguous at vertex {i} (its mirror {int(pairs[i])} mirrors to "
                         f"{int(pairs[pairs[i]])}); the mesh is too asymmetric or too dense there for --symmetry")
    e = topology.edges
    if e.size:
        code = lambda i, j: np.minimum(i, j) * topology.n_points + np.maximum(i, j)  # noqa: E731
        known = np.sort(code(e[:, 0], e[:, 1]))
        mapped = code(pairs[e[:, 0]], pairs[e[:, 1]])
        pos = np.minimum(np.searchsorted(known, mapped), len(known) - 1)
        missing = np.flatnonzero(known[pos] != mapped)
        if missing.size:
            i, j = (int(v) for v in e[missing[0]])
            raise InputError(f"{what}'s topology is not symmetric across {axis}: edge {i}-{j} mirrors to "
                             f"{int(pairs[i])}-{int(pairs[j])}, which is no edge; --symmetry needs a mirror-symmetric mesh")
    return Mirror(pairs, a)


def symmetric_composition(mirror: Mirror, topology: Topology, labels: np.ndarray, weights: np.ndarray,
                          residual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Labels and weights made exactly symmetric (w[i] == w[mirror(i)]), one candidate set per pair.

    Where a vertex and its mirror have the same candidate set, both take the
    mean of their rows (still in that set). Where they differ, the mesh's
    connected patches of such disagreeing pairs each take one side whole --
    the side whose vertices fit the sculpt better (lower summed residual) --
    so the result never averages two different sets nor speckles between sides.
    """
    m = mirror.pairs
    n = len(m)
    labels = labels.copy()
    weights = weights.copy()
    agree = labels == labels[m]
    weights[agree] = 0.5 * (weights[agree] + weights[m[agree]])
    differ = np.flatnonzero(~agree)
    if differ.size:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components

        e = topology.edges
        inside = ~agree[e[:, 0]] & ~agree[e[:, 1]]
        ee = e[inside]
        # a patch and its mirror image are one component (pairs joined too)
        rows = np.concatenate([ee[:, 0], differ])
        cols = np.concatenate([ee[:, 1], m[differ]])
        graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        _, comp = connected_components(graph, directed=False)
        side = np.arange(n) < m  # one representative of every pair
        for c in np.unique(comp[differ]):
            members = differ[comp[differ] == c]
            a = members[side[members]]
            b = m[a]
            src, dst = (a, b) if residual[a].sum() <= residual[b].sum() else (b, a)
            labels[dst] = labels[src]
            weights[dst] = weights[src]
    weights = 0.5 * (weights + weights[m])  # bit-for-bit symmetric (pairs are now in one set)
    return labels, weights
