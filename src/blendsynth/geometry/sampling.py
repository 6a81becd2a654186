"""A lower-resolution resampling of the mesh for the MRF (the paper's speed-up).

Seeds are spread by a voxel grid that respects the surface: the vertices of
one voxel are split into the pieces that are connected *inside* the voxel, so
an upper and a lower lip that share a voxel get a seed each. Every vertex then
joins the geodesically nearest seed (multi-source Dijkstra along edges), so a
sample's region follows the surface and never jumps across a slit. Every
connected component gets at least one sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from .topology import Topology

#: Voxel pieces smaller than this fraction of the median piece are not seeds
#: (slivers of surface clipped by a voxel corner); their vertices join a neighbour.
SLIVER_FRACTION = 0.25
#: Attempts at resizing the voxel grid to reach the requested sample count.
_RESIZE_STEPS = 6


@dataclass(frozen=True)
class Sampling:
    """Samples of a mesh.

    seeds : (S,) vertex id of each sample
    region : (n,) the sample each vertex belongs to
    edges : (Es, 2) pairs of samples whose regions touch (share a mesh edge)
    """

    seeds: np.ndarray
    region: np.ndarray
    edges: np.ndarray

    @property
    def n_samples(self) -> int:
        return int(self.seeds.size)

    def mean_operator(self) -> sp.csr_matrix:
        """(S, n) sparse: row s averages the vertices of region s."""
        n = self.region.size
        counts = np.bincount(self.region, minlength=self.n_samples).astype(np.float64)
        return sp.csr_matrix((1.0 / counts[self.region], (self.region, np.arange(n))), shape=(self.n_samples, n))


def sample_surface(points: np.ndarray, topology: Topology, target_count: int) -> Sampling:
    """About ``target_count`` well-spread samples (all vertices when the mesh is smaller).

    points : (n, 3) positions that define distances (the target sculpt).
    """
    n = topology.n_points
    if n <= target_count:
        region = np.arange(n)
        return Sampling(region.copy(), region, _region_graph(topology, region))
    points = np.asarray(points, dtype=np.float64)
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float(np.linalg.norm(hi - lo)) or 1.0
    lengths = np.linalg.norm(points[topology.edges[:, 1]] - points[topology.edges[:, 0]], axis=1)
    mean_edge = float(lengths.mean()) if lengths.size else extent / np.sqrt(n)
    # a surface of n vertices at spacing h, sampled every `size`, gives n (h/size)^2 samples
    size = mean_edge * np.sqrt(n / target_count)
    seeds = _voxel_seeds(points, topology, size)
    for _ in range(_RESIZE_STEPS - 1):  # resized until within 10% of the count
        ratio = seeds.size / target_count
        if 0.9 <= ratio <= 1.1:
            break
        size *= np.sqrt(ratio)
        seeds = _voxel_seeds(points, topology, size)
    e = topology.edges
    # tiny floor: csgraph reads an explicit zero as "no edge"
    w = np.concatenate([lengths, lengths]) + 1e-12 * extent
    graph = sp.csr_matrix((w, (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n))
    _, _, source = dijkstra(graph, directed=False, indices=seeds, min_only=True, return_predecessors=True)
    lookup = np.full(n, -1, dtype=np.int64)
    lookup[seeds] = np.arange(seeds.size)
    region = lookup[source]
    return Sampling(seeds, region, _region_graph(topology, region))


def _voxel_seeds(points: np.ndarray, topology: Topology, size: float) -> np.ndarray:
    """One seed per surface piece inside each voxel, at least one per component."""
    n = topology.n_points
    cell = np.floor((points - points.min(axis=0)) / size).astype(np.int64)
    # one integer per voxel, ordered as the rows (x, y, z) sort: the ids np.unique(cell, axis=0)
    # gives, without its row sort (decision 018)
    dims = cell.max(axis=0) + 1
    if float(np.prod(dims.astype(np.float64))) < 2.0**62:
        _, voxel = np.unique((cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2], return_inverse=True)
    else:  # a far outlier point: more voxels than an int64 key can number
        _, voxel = np.unique(cell, axis=0, return_inverse=True)
    voxel = voxel.ravel()
    e = topology.edges
    inside = voxel[e[:, 0]] == voxel[e[:, 1]]
    ei = e[inside]
    adj = sp.csr_matrix((np.ones(len(ei)), (ei[:, 0], ei[:, 1])), shape=(n, n))
    n_pieces, piece = connected_components(adj, directed=False)
    counts = np.bincount(piece, minlength=n_pieces)
    keep = counts >= SLIVER_FRACTION * np.median(counts)
    # a component none of whose pieces survived keeps its largest piece
    comp = topology.component
    comp_of_piece = np.zeros(n_pieces, dtype=np.int64)
    comp_of_piece[piece] = comp
    covered = np.zeros(topology.n_components, dtype=bool)
    covered[comp_of_piece[keep]] = True
    for c in np.flatnonzero(~covered):
        mine = np.flatnonzero(comp_of_piece == c)
        keep[mine[np.argmax(counts[mine])]] = True
    # seed = the vertex of the piece nearest the piece's centroid
    centroid: np.ndarray = np.stack([np.bincount(piece, weights=points[:, d], minlength=n_pieces) for d in range(3)], 1)
    centroid /= counts[:, None]
    dist = np.linalg.norm(points - centroid[piece], axis=1)
    order = np.lexsort((dist, piece))
    first = order[np.concatenate([[0], np.flatnonzero(np.diff(piece[order])) + 1])]
    seeds = first[keep[piece[first]]]
    return np.sort(seeds)


def _region_graph(topology: Topology, region: np.ndarray) -> np.ndarray:
    """Unique pairs (a < b) of regions joined by a mesh edge."""
    e = topology.edges
    a, b = region[e[:, 0]], region[e[:, 1]]
    diff = a != b
    lo, hi = np.minimum(a[diff], b[diff]), np.maximum(a[diff], b[diff])
    m = int(region.max()) + 1 if region.size else 1
    pairs = np.unique(lo * m + hi)
    return np.stack([pairs // m, pairs % m], axis=1)
