"""Mirror symmetry of a mesh, and making a composition and a shape symmetric.

``mirror_map`` pairs every vertex with its mirror image across the plane
through the points' centroid normal to an axis, by position, connected
component *and* topology. First each component is given its mirror
component (itself for a face, the other one for a left/right eyeball pair)
by where its vertices' reflections land; a vertex's mirror is then looked
for only on its component's mirror, so the coincident vertices of different
shells (around a head's eyes, up to eight at one place) never tie. Within
that component, vertices whose reflection lands unambiguously on one vertex
(mutually) are the seeds; from each matched pair the pairing spreads across
the mesh's edges, a neighbour of one matched to the neighbour of the other
whose edge is the mirror image of its own. So coincident vertices of one
shell (lips) are told apart by their neighbours, and a sculpt's broad
asymmetries (a cheek fuller on one side) do not mislead it.
A pairing is an involution and maps edges to edges. The few vertices with no
mirror (a production head has some) keep their own values, with a note; the
map is refused when more than ``MAX_UNPAIRED`` of the vertices have none,
or when a paired vertex lies further than ``tolerance`` (x the bounding-box
diagonal) from the mirror image of its partner's place.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .topology import Topology

AXES = {"x": 0, "y": 1, "z": 2}
#: A sculpt is symmetric when each paired vertex lies within this fraction of the
#: bounding-box diagonal of where the symmetric shape puts it (half the distance
#: between it and its partner's reflection): 1% of a head is a few millimetres.
MIRROR_TOLERANCE = 0.01
#: At most this fraction of the vertices may have no mirror (ICT-FaceKit's full head pairs all
#: its 26,719, 146 of them only to within a fifth of an edge, where its shells are not quite
#: symmetric; a sculpt's asymmetries leave some unpaired); more means the mesh is not symmetric.
MAX_UNPAIRED = 0.02
#: A seed's reflection lands within this fraction of its local edge length of its mirror,
#: and the next candidate is at least that much further: no doubt which vertex it is.
SEED_RADIUS = 0.25
#: A component's mirror is voted for by its vertices' reflections: each votes for the components
#: of its nearest vertex and of those at that vertex's place, within 2 x SEED_RADIUS of its edge
#: length, among this many nearest (ICT-FaceKit's head has up to eight vertices of different
#: shells at one place, around its eyes).
VOTE_NEIGHBOURS = 12
#: Vertices within this fraction of an edge of each other are at one place (coincident shells):
#: each of their shells gets the vote. Only these, not every vertex within SEED_RADIUS: a head's
#: three shells along each eyelid lie within half an edge of each other, and a sculpt's bulge of 0.3% of
#: the head moved one layer's reflections nearer the next layer's than its own.
COINCIDENT = 0.01
#: Spreading along an edge: the mirrored edge may differ from the neighbour's own edge by
#: this fraction of its length (a sculpt's asymmetry bends edges little; a wrong
#: neighbour differs by about the whole edge).
EDGE_MATCH = 0.5


@dataclass(frozen=True)
class Mirror:
    """Vertex i <-> ``pairs[i]`` across the plane normal to ``axis`` (0, 1, 2).

    ``paired`` is False for the vertices with no mirror; for them ``pairs[i] == i``
    and every operation leaves them as they are.
    """

    pairs: np.ndarray
    axis: int
    paired: np.ndarray | None = None

    @property
    def unpaired(self) -> int:
        return 0 if self.paired is None else int((~self.paired).sum())

    def reflect_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Vectors (..., 3) reflected (the axis component negated)."""
        out = np.array(vectors, dtype=np.float64, copy=True)
        out[..., self.axis] *= -1.0
        return out

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """Points (n, 3) reflected across their own mirror plane (through the centroid of
        the paired vertices along the axis), each moved to its mirror vertex: a symmetric
        shape is unchanged (and so is a vertex without a mirror)."""
        points = np.asarray(points, dtype=np.float64)
        centre = float(points[:, self.axis].mean() if self.paired is None else points[self.paired, self.axis].mean())
        out = self.reflect_vectors(points)[self.pairs]
        out[:, self.axis] += 2.0 * centre
        if self.paired is not None:
            out[~self.paired] = points[~self.paired]
        return out

    def symmetrize_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """(n, 3) per-vertex vectors made mirror-symmetric (those of vertices without a mirror kept)."""
        vectors = np.asarray(vectors, dtype=np.float64)
        out = 0.5 * (vectors + self.reflect_vectors(vectors)[self.pairs])
        if self.paired is not None:
            out[~self.paired] = vectors[~self.paired]
        return out

    def symmetrize(self, points: np.ndarray) -> np.ndarray:
        """The symmetric part of a shape: the mean of it and its reflection (exactly symmetric)."""
        sym = 0.5 * (np.asarray(points, dtype=np.float64) + self.reflect(points))
        return 0.5 * (sym + self.reflect(sym))  # rounding removed: sym[m] is exactly sym's reflection

    def asymmetry(self, points: np.ndarray) -> np.ndarray:
        """(n,) how far each vertex is from the symmetric shape: half the distance to its
        partner's reflection (0 for vertices without a mirror)."""
        return 0.5 * np.linalg.norm(self.reflect(points) - np.asarray(points, dtype=np.float64), axis=1)


def _spread(pairs: np.ndarray, queue: deque, points: np.ndarray, a: int, adj) -> None:
    """Match the neighbours of matched pairs, edge by mirrored edge (``pairs`` -1 = unmatched)."""
    indptr, indices = adj.indptr, adj.indices
    while queue:
        i = queue.popleft()
        j = pairs[i]
        ri = indices[indptr[i] : indptr[i + 1]]
        rj = indices[indptr[j] : indptr[j + 1]]
        ri = ri[pairs[ri] < 0]
        rj = rj[pairs[rj] < 0]
        if not ri.size or not rj.size:
            continue
        own = points[ri] - points[i]
        own[:, a] *= -1.0  # the neighbours' edges, mirrored
        theirs = points[rj] - points[j]
        cost = np.linalg.norm(own[:, None, :] - theirs[None, :, :], axis=2)  # (|ri|, |rj|)
        length = np.linalg.norm(own, axis=1)
        best_b = np.argmin(cost, axis=1)
        best_a = np.argmin(cost, axis=0)
        for x in range(len(ri)):
            y = best_b[x]
            va, vb = int(ri[x]), int(rj[y])
            if best_a[y] != x or cost[x, y] > EDGE_MATCH * length[x] or pairs[va] >= 0 or pairs[vb] >= 0:
                continue
            pairs[va], pairs[vb] = vb, va
            queue.append(va)
            if vb != va:
                queue.append(vb)


def _complete_by_topology(pairs: np.ndarray, adj) -> None:
    """Pair the unmatched vertices whose matched neighbours name one mirror: the one
    unmatched vertex adjacent to all their partners (a vertex the sculpt moved far from
    its mirror's place is still its mirror; the tolerance check then judges it)."""
    indptr, indices = adj.indptr, adj.indices
    ring = lambda v: indices[indptr[v] : indptr[v + 1]]  # noqa: E731
    for _ in range(8):
        changed = False
        for v in np.flatnonzero(pairs < 0).tolist():
            if pairs[v] >= 0:
                continue
            known = ring(v)
            known = known[pairs[known] >= 0]
            if len(known) < 2:
                continue
            cands = None
            for u in pairs[known].tolist():
                r = set(ring(u).tolist())
                cands = r if cands is None else cands & r
                if not cands:
                    break
            free = [c for c in (cands or ()) if pairs[c] < 0]
            if len(free) == 1:
                w = free[0]
                pairs[v], pairs[w] = w, v
                changed = True
        if not changed:
            break


def _edge_lengths(points: np.ndarray, topology: Topology) -> np.ndarray:
    """(n,) the mean length of each vertex's edges (the mesh's median for isolated vertices)."""
    e = topology.edges
    n = topology.n_points
    if not e.size:
        return np.ones(n)
    length = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    total = np.bincount(e.ravel(), weights=np.repeat(length, 2), minlength=n)
    count = np.bincount(e.ravel(), minlength=n)
    h = np.where(count > 0, total / np.maximum(count, 1), np.median(length))
    return np.maximum(h, 1e-12 * (np.median(length) or 1.0))


def _seed_clusters(seeds: np.ndarray, partner: np.ndarray, topology: Topology) -> list[np.ndarray]:
    """The seeds grouped into clusters that agree with each other (an edge between two
    seeds whose partners are adjacent too), largest first. A broad asymmetry can make a
    patch of seeds agree on a pairing shifted by an edge or two; the mesh's symmetric
    bulk is the largest cluster, so it spreads first and wins."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    n = topology.n_points
    is_seed = np.zeros(n, dtype=bool)
    is_seed[seeds] = True
    e = topology.edges
    if not e.size or not seeds.size:
        return [seeds[i : i + 1] for i in range(len(seeds))]
    ee = e[is_seed[e[:, 0]] & is_seed[e[:, 1]]]
    ee = ee[_are_edges(partner[ee[:, 0]], partner[ee[:, 1]], topology)]
    graph = csr_matrix((np.ones(len(ee)), (ee[:, 0], ee[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    lab = label[seeds]
    order = np.argsort(lab, kind="stable")
    groups = np.split(seeds[order], np.flatnonzero(np.diff(lab[order])) + 1)
    return sorted(groups, key=len, reverse=True)


def _component_mirror(points: np.ndarray, reflected: np.ndarray, topology: Topology, h: np.ndarray) -> np.ndarray:
    """(C,) the component each component's mirror image lies on (itself for a component that is
    its own mirror, the other for a left/right pair), -1 for none.

    Each vertex votes once for the component of the vertex nearest its reflection, and for those
    of the vertices at that vertex's place (``COINCIDENT``), if near enough. Components c
    and d score the votes of c's vertices for d plus d's for c, as a fraction of their vertices
    (so a component's own image counts twice: it is both ways). Pairs are taken best first: the
    higher fraction, then components of one shape (vertex and edge counts: an eyeball and the
    tear film on the same points differ there), then a component's own image, then index order;
    a pair is taken when neither component has a mirror yet. Every component has one mirror, so
    ``mirror[mirror[c]] == c``.
    """
    from scipy.spatial import cKDTree

    n = len(points)
    comp = topology.component
    nc = topology.n_components
    k = min(VOTE_NEIGHBOURS, n)
    dist, near = cKDTree(points).query(reflected, k=k)
    dist, near = np.asarray(dist).reshape(n, k), np.asarray(near).reshape(n, k)
    near_enough = (dist <= 2 * SEED_RADIUS * h[:, None]) & (dist <= dist[:, :1] + COINCIDENT * h[:, None])
    rows, cols = np.nonzero(near_enough)  # the nearest vertex and those at its place
    voted = np.unique(rows * nc + comp[near[rows, cols]])  # (vertex, component), once each
    src, dst = comp[voted // nc], voted % nc
    lo, hi = np.minimum(src, dst), np.maximum(src, dst)
    code, inverse = np.unique(lo * nc + hi, return_inverse=True)
    lo, hi = code // nc, code % nc
    score = np.bincount(inverse.ravel(), minlength=len(code)) * np.where(lo == hi, 2.0, 1.0)
    size = np.bincount(comp, minlength=nc)
    edges = np.bincount(comp[topology.edges[:, 0]], minlength=nc) if topology.edges.size else np.zeros(nc, dtype=np.int64)
    fraction = score / (size[lo] + size[hi])
    other_shape = (size[lo] != size[hi]) | (edges[lo] != edges[hi])
    mirror = np.full(nc, -1, dtype=np.int64)
    for p in np.lexsort((hi, lo, lo != hi, other_shape, -fraction)).tolist():  # one loop per candidate pair of components
        c, d = int(lo[p]), int(hi[p])
        if mirror[c] < 0 and mirror[d] < 0:
            mirror[c], mirror[d] = d, c
    return mirror


def _candidates(points: np.ndarray, reflected: np.ndarray, topology: Topology, mirror: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, k) distances from each vertex's reflection to its nearest vertices on its component's
    mirror component, nearest first, and (n, k) those vertices (inf and the vertex itself where
    there are fewer, and for a component with no mirror).

    One query of a tree whose points carry their component as a fourth coordinate, spaced
    further apart than any two points: a vertex's reflection, carrying its mirror component's,
    finds that component's vertices before any other's (and no other within the bound)."""
    from scipy.spatial import cKDTree

    n = len(points)
    comp = topology.component
    span = float(np.ptp(np.concatenate([points, reflected]), axis=0).max()) or 1.0
    step = 4.0 * span  # more than any distance between a reflection and a point
    own = np.c_[points, step * comp]
    target = np.where(mirror[comp] >= 0, mirror[comp], -2 - comp)  # no mirror: far from every component
    query = np.c_[reflected, step * target]
    k = min(6, n)  # a vertex and its coincident copies on one shell (lips) and their next neighbours
    dist, near = cKDTree(own).query(query, k=k, distance_upper_bound=0.5 * step)
    dist, near = np.asarray(dist).reshape(n, k), np.asarray(near).reshape(n, k)
    missing = near >= n
    near[missing] = np.broadcast_to(np.arange(n)[:, None], near.shape)[missing]
    dist[missing] = np.inf
    return dist, near


def _pair(points: np.ndarray, topology: Topology, a: int, centre: float) -> np.ndarray:
    """(n,) each vertex's mirror across the plane at ``centre``, or -1: seed clusters spread
    one by one (largest first), then seeds among the vertices left, less strictly; every
    vertex's mirror is on its component's mirror component."""
    n = len(points)
    reflected = points.copy()
    reflected[:, a] = 2.0 * centre - points[:, a]
    h = _edge_lengths(points, topology)
    dist, near = _candidates(points, reflected, topology, _component_mirror(points, reflected, topology, h))
    second = dist[:, 1] if dist.shape[1] > 1 else np.full(n, np.inf)
    nearest = near[:, 0]
    mutual = nearest[nearest] == np.arange(n)
    pairs = np.full(n, -1, dtype=np.int64)
    adj = topology.adjacency.tocsr()
    for radius in (SEED_RADIUS, 2 * SEED_RADIUS):
        clear = mutual & (dist[:, 0] <= radius * h) & (second >= dist[:, 0] + SEED_RADIUS * h)
        for cluster in _seed_clusters(np.flatnonzero(clear & (pairs < 0)), nearest, topology):
            queue: deque[int] = deque()
            for i in cluster.tolist():
                j = int(nearest[i])
                if pairs[i] < 0 and pairs[j] < 0:
                    pairs[i], pairs[j] = j, i
                    queue.append(i)
                    if j != i:
                        queue.append(j)
            _spread(pairs, queue, points, a, adj)
    _seed_lonely_components(pairs, dist, near, h, topology, points, a, adj)
    _complete_by_topology(pairs, adj)
    return pairs


def _seed_lonely_components(pairs, dist, near, h, topology, points, a, adj) -> None:
    """A component with no pair yet (no seed on it was clear: coincident vertices of one
    shell, or reflections that land between two vertices) is seeded at its best-fitting
    vertex; among the candidates tied with the nearest (all on its mirror component) the
    first is its mirror."""
    comp = topology.component
    done = np.zeros(topology.n_components, dtype=bool)
    done[np.unique(comp[pairs >= 0])] = True
    order = np.argsort(dist[:, 0] / h, kind="stable")
    for i in order.tolist():
        c = comp[i]
        if done[c] or pairs[i] >= 0:
            continue
        if dist[i, 0] > 2 * SEED_RADIUS * h[i]:
            continue  # nothing lands near this vertex's mirror place; try its component's next
        tied = [int(j) for j, d in zip(near[i], dist[i]) if d <= dist[i, 0] + SEED_RADIUS * h[i] and pairs[j] < 0]
        if not tied:
            continue
        j = min(tied)
        pairs[i], pairs[j] = j, i
        done[c] = done[comp[j]] = True
        _spread(pairs, deque([i] if i == j else [i, j]), points, a, adj)


def _are_edges(i: np.ndarray, j: np.ndarray, topology: Topology) -> np.ndarray:
    """(m,) bool: whether each (i, j) is an edge of the mesh."""
    e = topology.edges
    if not e.size or not len(i):
        return np.zeros(len(i), dtype=bool)
    code = lambda u, v: np.minimum(u, v) * topology.n_points + np.maximum(u, v)  # noqa: E731
    known = np.sort(code(e[:, 0], e[:, 1]))
    mapped = code(np.asarray(i), np.asarray(j))
    pos = np.minimum(np.searchsorted(known, mapped), len(known) - 1)
    return known[pos] == mapped


def _drop_broken_edges(pairs: np.ndarray, topology: Topology) -> None:
    """Unpair the vertices of edges that do not map to edges (in place)."""
    e = topology.edges
    if not e.size:
        return
    ee = e[(pairs[e[:, 0]] >= 0) & (pairs[e[:, 1]] >= 0)]
    bad = np.unique(ee[~_are_edges(pairs[ee[:, 0]], pairs[ee[:, 1]], topology)])
    if bad.size:
        partners = pairs[bad]
        pairs[bad] = -1
        pairs[partners] = -1


def mirror_map(points: np.ndarray, topology: Topology, axis: str, tolerance: float = MIRROR_TOLERANCE, what: str = "the sculpt") -> Mirror:
    """The mirror pairing of ``points``' vertices across the plane normal to ``axis`` ("x", "y" or "z")."""
    if axis not in AXES:
        raise InputError(f"symmetry axis must be one of {', '.join(AXES)}, got {axis!r}")
    a = AXES[axis]
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    diag = float(np.linalg.norm(np.ptp(points, axis=0))) or 1.0
    centre = float(points[:, a].mean())
    for _ in range(3):  # parts without a mirror move the centroid off the plane: re-centre on the paired
        pairs = _pair(points, topology, a, centre)
        _drop_broken_edges(pairs, topology)
        paired = pairs >= 0
        if not paired.any() or abs(points[paired, a].mean() - centre) <= 1e-9 * diag:
            break
        centre = float(points[paired, a].mean())
    paired = pairs >= 0
    missing = int((~paired).sum())
    if missing > MAX_UNPAIRED * n:
        first = int(np.argmin(paired))
        raise InputError(
            f"{what} is not symmetric across {axis}: {missing} of {n} vertices ({missing / n * 100:.1f}%, more than "
            f"{MAX_UNPAIRED * 100:g}%) have no mirror, the first vertex {first} at ({points[first, 0]:.4g}, "
            f"{points[first, 1]:.4g}, {points[first, 2]:.4g}); use a symmetric mesh, another axis, or leave out --symmetry"
        )
    mirror = Mirror(np.where(paired, pairs, np.arange(n)), a, paired)
    off = mirror.asymmetry(points)
    worst = int(np.argmax(off))
    if off[worst] > tolerance * diag:
        raise InputError(
            f"{what} is not symmetric across {axis} within {tolerance * 100:g}% of its size: vertex {worst} at "
            f"({points[worst, 0]:.4g}, {points[worst, 1]:.4g}, {points[worst, 2]:.4g}) is {off[worst] / diag * 100:.2g}% "
            f"away from its mirror image's place; use a symmetric sculpt, another axis, or leave out --symmetry"
        )
    return mirror


def symmetric_composition(
    mirror: Mirror, topology: Topology, labels: np.ndarray, weights: np.ndarray, residual: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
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
