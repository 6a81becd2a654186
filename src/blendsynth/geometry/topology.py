"""Polygon topology: edges, oriented incidence matrix, connected components.

Faces are stored as USD stores them: ``face_counts`` (number of corners of each
face) and ``face_indices`` (the corners, concatenated). Quads, triangles and
n-gons mix freely. Degenerate faces (a corner repeated) contribute only their
non-degenerate edges; vertices used by no face are isolated components of their
own.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import InputError


@dataclass(frozen=True, eq=False)
class Topology:
    """The connectivity shared by every character (and the target).

    Attributes
    ----------
    n_points : int
    face_counts : (F,) int array
    face_indices : (sum(face_counts),) int array
    """

    n_points: int
    face_counts: np.ndarray
    face_indices: np.ndarray

    @classmethod
    def from_faces(cls, face_counts, face_indices, n_points: int) -> Topology:
        """Build a topology, checking every index.

        Raises
        ------
        InputError
            When counts and indices disagree or an index is out of range.
        """
        counts = np.asarray(face_counts, dtype=np.int64).ravel()
        indices = np.asarray(face_indices, dtype=np.int64).ravel()
        n_points = int(n_points)
        if n_points <= 0:
            raise InputError(f"a mesh needs at least one point, got n_points={n_points}")
        if counts.size and counts.min() < 3:
            bad = int(np.argmax(counts < 3))
            raise InputError(f"face {bad} has {counts[bad]} corners; every face needs at least 3 (faceVertexCounts)")
        if int(counts.sum()) != indices.size:
            raise InputError(f"faceVertexCounts add up to {int(counts.sum())} but there are {indices.size} faceVertexIndices")
        if indices.size and (indices.min() < 0 or indices.max() >= n_points):
            bad = int(np.argmax((indices < 0) | (indices >= n_points)))
            face = int(np.searchsorted(np.cumsum(counts), bad, side="right"))
            raise InputError(
                f"face {face} uses vertex index {int(indices[bad])}, outside 0..{n_points - 1} (the mesh has {n_points} points)"
            )
        counts.setflags(write=False)
        indices.setflags(write=False)
        return cls(n_points, counts, indices)

    @cached_property
    def face_starts(self) -> np.ndarray:
        """(F,) offset of each face's first corner in ``face_indices``."""
        return np.concatenate([[0], np.cumsum(self.face_counts)[:-1]]).astype(np.int64)

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) int array of undirected edges ``i < j``, sorted, no duplicates."""
        if self.face_indices.size == 0:
            return np.zeros((0, 2), dtype=np.int64)
        corner = np.arange(self.face_indices.size)
        face_of = np.repeat(np.arange(self.face_counts.size), self.face_counts)
        nxt = corner + 1
        last = self.face_starts + self.face_counts - 1
        wrap = np.zeros(self.face_indices.size, dtype=bool)
        wrap[last] = True
        nxt[wrap] = self.face_starts[face_of[wrap]]
        a = self.face_indices[corner]
        b = self.face_indices[nxt]
        keep = a != b  # degenerate faces repeat a corner: that "edge" has no length
        lo = np.minimum(a[keep], b[keep])
        hi = np.maximum(a[keep], b[keep])
        pairs = np.unique(lo * self.n_points + hi)
        return np.stack([pairs // self.n_points, pairs % self.n_points], axis=1)

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    @cached_property
    def incidence(self) -> sp.csr_matrix:
        """(E, n) oriented incidence matrix D: ``(D x)[e] = x[j] - x[i]`` for edge (i, j)."""
        e = self.n_edges
        rows = np.repeat(np.arange(e), 2)
        cols = self.edges.ravel()
        vals = np.tile([-1.0, 1.0], e)
        return sp.csr_matrix((vals, (rows, cols)), shape=(e, self.n_points))

    @cached_property
    def graph_laplacian(self) -> sp.csr_matrix:
        """(n, n) uniform graph Laplacian ``D^T D`` (degree on the diagonal, -1 per edge)."""
        d = self.incidence
        return (d.T @ d).tocsr()

    @cached_property
    def adjacency(self) -> sp.csr_matrix:
        """(n, n) symmetric 0/1 vertex adjacency."""
        e = self.edges
        data = np.ones(2 * len(e))
        rows = np.concatenate([e[:, 0], e[:, 1]])
        cols = np.concatenate([e[:, 1], e[:, 0]])
        return sp.csr_matrix((data, (rows, cols)), shape=(self.n_points, self.n_points))

    @cached_property
    def _components(self) -> tuple[int, np.ndarray]:
        count, labels = connected_components(self.adjacency, directed=False)
        return int(count), labels.astype(np.int64)

    @property
    def n_components(self) -> int:
        """Number of connected components (isolated vertices count as one each)."""
        return self._components[0]

    @property
    def component(self) -> np.ndarray:
        """(n,) component id of every vertex, 0..n_components-1."""
        return self._components[1]

    @cached_property
    def degree(self) -> np.ndarray:
        """(n,) number of edges at each vertex."""
        return np.asarray(self.adjacency.sum(axis=1)).ravel().astype(np.int64)

    def triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """Every fan triangulation of every face, with weights that average them.

        A face with m corners contributes, for each of its m corners as fan
        apex, the m-2 fan triangles with weight 1/m: a triangle counts once, a
        quad as the mean of its two diagonal splits, so the result does not
        depend on where a polygon's corner list starts. That is m(m-2)
        triangles, so faces of more than ``AVERAGED_FAN_CORNERS`` corners (caps,
        n-gons) take the one fan from their first corner instead: linear size.

        Returns
        -------
        tris : (T, 3) int array
        weights : (T,) float array
        """
        tris, weights = [], []
        for m in np.unique(self.face_counts):
            m = int(m)
            starts = self.face_starts[self.face_counts == m]
            corners = self.face_indices[starts[:, None] + np.arange(m)]  # (F_m, m)
            apexes = range(m) if m <= AVERAGED_FAN_CORNERS else (0,)
            for apex in apexes:
                for t in range(1, m - 1):
                    tri = corners[:, [apex, (apex + t) % m, (apex + t + 1) % m]]
                    tris.append(tri)
                    weights.append(np.full(len(tri), 1.0 / len(apexes)))
        if not tris:
            return np.zeros((0, 3), dtype=np.int64), np.zeros(0)
        return np.concatenate(tris), np.concatenate(weights)


#: Faces with at most this many corners average all their fan triangulations
#: (m(m-2) triangles each); larger ones use a single fan: averaging grows as m^3, and a
#: face of thousands of corners would take minutes and gigabytes (decision 018).
AVERAGED_FAN_CORNERS = 8


def first_topology_difference(a: Topology, b: Topology) -> str | None:
    """Describe where two topologies first differ, or return None when equal."""
    if a.n_points != b.n_points:
        return f"{b.n_points} points instead of {a.n_points}"
    if a.face_counts.size != b.face_counts.size:
        return f"{b.face_counts.size} faces instead of {a.face_counts.size}"
    diff = np.flatnonzero(a.face_counts != b.face_counts)
    if diff.size:
        f = int(diff[0])
        return f"face {f} has {b.face_counts[f]} corners instead of {a.face_counts[f]}"
    diff = np.flatnonzero(a.face_indices != b.face_indices)
    if diff.size:
        k = int(diff[0])
        f = int(np.searchsorted(np.cumsum(a.face_counts), k, side="right"))
        return (
            f"face {f} uses vertex {int(b.face_indices[k])} where the first character "
            f"uses {int(a.face_indices[k])} (faceVertexIndices[{k}])"
        )
    return None


def vertex_normals(points: np.ndarray, topology: Topology) -> np.ndarray:
    """(n, 3) unit area-weighted vertex normals (zero where a vertex has no area).

    Polygons use their fan triangulations (see ``Topology.triangles``), so the
    result does not depend on where a face's corner list starts.
    """
    tris, w = topology.triangles()
    p = np.asarray(points, dtype=np.float64)
    out = np.zeros_like(p)
    if len(tris):
        fn = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]) * w[:, None]
        for c in range(3):
            for d in range(3):
                out[:, d] += np.bincount(tris[:, c], fn[:, d], len(p))
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, length, out=np.zeros_like(out), where=length > 0)
