"""--symmetry on meshes of several shells: a vertex's mirror is on its component's mirror component.

The full ICT-FaceKit head (../shared/data/ict_full_head, MIT, read in place: nothing derived from it
is committed) has 56 shells, up to eight vertices of different shells at one place, and some
vertices whose reflection lands exactly on another shell's vertex while their own shell's mirror
is a little off. The small hand-made meshes isolate each case: coincident shells, a shell that
mirrors another, reflections that tie between shells.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.spatial import cKDTree

from blendsynth import CharacterSet, SynthOptions, Synthesizer, compose
from blendsynth.geometry.symmetry import mirror_map
from blendsynth.geometry.topology import Topology
from usd_helpers import SHARED

ICT_HEAD = os.path.join(SHARED, "data", "ict_full_head", "ict_full_head.npz")
needs_head = pytest.mark.skipif(
    not os.path.isfile(ICT_HEAD), reason="needs ../shared/data/ict_full_head/ict_full_head.npz beside the checkout"
)
#: Exact, for float32 centimetres: a few units in the last place of a 10 cm coordinate (the head's
#: diagonal is 47.5 cm); its exact mirrors are the same set from 1e-8 to 1e-7.
EXACT = 1e-7


@pytest.fixture(scope="module")
def head():
    data = np.load(ICT_HEAD)
    points = data["neutral"].astype(np.float64)
    return points, Topology.from_faces(data["face_vertex_counts"], data["face_vertex_indices"], len(points))


@pytest.fixture(scope="module")
def head_mirror(head):
    return mirror_map(*head, "x")


def reflection(points):
    out = points.copy()
    out[:, 0] *= -1.0  # the head's mirror plane is x = 0
    return out


def within(points, places, tol):
    """(vertex, place) pairs: every vertex within ``tol`` of each place."""
    found = cKDTree(points).sparse_distance_matrix(cKDTree(places), tol, output_type="coo_matrix")
    return found.row, found.col


def component_mirrors(points, topology, tol):
    """(C,) each component's mirror: of the components with as many vertices, the one that holds
    the most of its vertices' reflections (exactly), and how sure: (C,) the best count less the next."""
    comp, nc = topology.component, topology.n_components
    j, i = within(points, reflection(points), tol)
    count = np.zeros((nc, nc), dtype=np.int64)
    np.add.at(count, (comp[i], comp[j]), 1)
    size = np.bincount(comp)
    count[size[:, None] != size[None, :]] = 0
    ranked = np.sort(count, axis=1)
    return np.argmax(count, axis=1), ranked[:, -1] - ranked[:, -2]


def exact_mutual_mirrors(points, topology, tol):
    """(n,) j for every vertex i with an exact mutual mirror, else -1: j is the only vertex of
    the mirror of i's component within ``tol`` of i's reflection, and i likewise for j."""
    n = len(points)
    comp = topology.component
    mirror, _ = component_mirrors(points, topology, tol)
    j, i = within(points, reflection(points), tol)
    keep = comp[j] == mirror[comp[i]]
    j, i = j[keep], i[keep]
    only = np.bincount(i, minlength=n)[i] == 1
    partner = np.full(n, -1)
    partner[i[only]] = j[only]
    has = partner >= 0
    has[has] = partner[partner[has]] == np.flatnonzero(has)
    return np.where(has, partner, -1)


def maps_edges_to_edges(mirror, topology):
    e, n = topology.edges, topology.n_points
    a, b = mirror.pairs[e[:, 0]], mirror.pairs[e[:, 1]]
    return bool(np.isin(np.minimum(a, b) * n + np.maximum(a, b), e[:, 0] * n + e[:, 1]).all())


@pytest.mark.slow  # the head's mirror map
@needs_head
def test_every_vertex_of_the_full_head_with_an_exact_mutual_mirror_is_paired_with_it(head, head_mirror):
    points, topo = head
    diag = np.linalg.norm(np.ptp(points, axis=0))
    comp_mirror, margin = component_mirrors(points, topo, EXACT * diag)
    assert np.array_equal(comp_mirror[comp_mirror], np.arange(topo.n_components)) and margin.min() > 0  # shells' mirrors: no doubt
    assert len(set(comp_mirror.tolist())) == topo.n_components and (comp_mirror != np.arange(topo.n_components)).sum() == 54
    exact = exact_mutual_mirrors(points, topo, EXACT * diag)
    has = exact >= 0
    assert 26_500 < has.sum() < topo.n_points  # most, not all
    m = head_mirror
    assert np.array_equal(m.pairs[has], exact[has])
    # and no vertex is paired with a non-mirror: the partner is on the component's mirror, at the
    # vertex's reflection to within a quarter of its edges' mean length (the next vertex is a whole
    # edge away; the worst, inside the mouth, is 0.18 off: its shell is a little asymmetric there), and
    # every edge maps to an edge
    comp = topo.component
    assert np.array_equal(comp[m.pairs], comp_mirror[comp])
    e = topo.edges
    length = np.bincount(e.ravel(), np.repeat(np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1), 2), topo.n_points)
    length /= np.bincount(e.ravel(), minlength=topo.n_points)
    off = np.linalg.norm(points[m.pairs] - reflection(points), axis=1)
    assert (off[~has] <= 0.25 * length[~has]).all() and off[~has].max() > EXACT * diag  # a little off, not exact
    assert np.array_equal(m.pairs[m.pairs], np.arange(topo.n_points)) and maps_edges_to_edges(m, topo)
    assert m.unpaired == 0


@pytest.mark.slow  # the head's mirror map
@needs_head
def test_a_vertex_of_the_head_whose_reflection_lands_on_another_shell_is_paired_on_its_own(head, head_mirror):
    """The issue's 90 'unmirrored' vertices: their nearest mirror is another shell's vertex
    (an eyelid's reflection on a vertex of another shell around the eye); their own mirror is on their shell's mirror."""
    points, topo = head
    diag = np.linalg.norm(np.ptp(points, axis=0))
    dist, nearest = cKDTree(points).query(reflection(points))
    mutual = (dist <= EXACT * diag) & (nearest[nearest] == np.arange(topo.n_points))
    comp = topo.component
    comp_mirror, _ = component_mirrors(points, topo, EXACT * diag)
    elsewhere = mutual & (comp[nearest] != comp_mirror[comp])
    assert mutual.sum() == 26_293 and elsewhere.sum() == 90
    m = head_mirror
    assert (m.pairs[elsewhere] != nearest[elsewhere]).all()
    assert np.array_equal(comp[m.pairs[elsewhere]], comp_mirror[comp[elsewhere]])
    assert np.abs(m.reflect(points) - points)[elsewhere].max() <= 1e-3 * diag


@pytest.mark.slow  # the head's mirror map
@needs_head
def test_a_bulge_on_one_side_of_the_head_does_not_swap_the_shells_along_its_eyelids(head, head_mirror):
    """The head has three shells along each eyelid, within half an edge of each other: a bulge of
    0.3% of its size moves one shell's reflections nearer the next shell's than its own."""
    points, topo = head
    diag = np.linalg.norm(np.ptp(points, axis=0))
    x = (points[:, 0] - points[:, 0].min()) / np.ptp(points[:, 0])
    bulge = points.copy()
    bulge[:, 2] += 2 * 0.003 * diag * np.exp(-((x - 0.8) ** 2) / 0.01)
    m = mirror_map(bulge, topo, "x")
    assert m.unpaired == 0 and np.array_equal(m.pairs, head_mirror.pairs)


# --- hand-made meshes ---------------------------------------------------------------------------


def strip(x0, x1, cols, rows=5, top=1.0):
    """A rows x cols grid of quads over x in [x0, x1], y in [0, top], bent (a patch of a face)."""
    u, v = np.meshgrid(np.linspace(x0, x1, cols), np.linspace(0.0, top, rows))
    points = np.stack([u.ravel(), v.ravel(), 0.1 * np.cos(2 * u.ravel()) * np.sin(3 * v.ravel())], axis=1)
    vid = np.arange(rows * cols).reshape(rows, cols)
    quads = np.stack([vid[:-1, :-1], vid[:-1, 1:], vid[1:, 1:], vid[1:, :-1]], axis=-1).reshape(-1, 4)
    return points, [list(q) for q in quads]


def eyeball(centre, lat=6, lon=8):
    """A UV sphere of quads with triangle fans at the poles."""
    th, ph = np.meshgrid(np.linspace(0, np.pi, lat + 1)[1:-1], np.linspace(0, 2 * np.pi, lon, endpoint=False), indexing="ij")
    ring = np.stack([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)], axis=-1).reshape(-1, 3)
    points = 0.5 * np.concatenate([ring, [[0, 1, 0], [0, -1, 0]]]) + centre
    vid = np.arange(len(ring)).reshape(lat - 1, lon)
    top, bottom = len(ring), len(ring) + 1
    faces = [[vid[r, c], vid[r, (c + 1) % lon], vid[r + 1, (c + 1) % lon], vid[r + 1, c]] for r in range(lat - 2) for c in range(lon)]
    faces += [[top, vid[0, (c + 1) % lon], vid[0, c]] for c in range(lon)]
    faces += [[bottom, vid[-1, c], vid[-1, (c + 1) % lon]] for c in range(lon)]
    return points, faces


def triangulated(shell):
    """The same points, every quad split in two: a coincident shell of another shape (a tear film)."""
    points, faces = shell
    return points, [t for f in faces for t in ([f] if len(f) == 3 else [[f[0], f[1], f[2]], [f[0], f[2], f[3]]])]


def mirrored(shell):
    points, faces = shell
    return reflection(points), faces


def mesh(*shells):
    """The shells as one mesh; component k is shell k (each shell is connected)."""
    points, faces, base = [], [], 0
    for p, f in shells:
        points.append(p)
        faces += [[base + i for i in x] for x in f]
        base += len(p)
    points = np.concatenate(points)
    topo = Topology.from_faces([len(f) for f in faces], np.concatenate(faces), len(points))
    assert topo.n_components == len(shells)
    return points, topo


def shell_pairs(mirror, topo):
    """{component: the component its vertices are paired on} (one each, or the test fails)."""
    comp = topo.component
    found = {}
    for c, d in set(zip(comp[mirror.paired].tolist(), comp[mirror.pairs[mirror.paired]].tolist())):
        assert c not in found, f"component {c} is paired on both {found[c]} and {d}"
        found[c] = d
    return found


def assert_exact_mirror(mirror, points, topo):
    assert np.array_equal(mirror.pairs[mirror.pairs], np.arange(len(points)))
    assert maps_edges_to_edges(mirror, topo)
    assert mirror.asymmetry(points).max() < 1e-12


def test_two_coincident_copies_of_a_symmetric_strip_are_each_their_own_mirror():
    points, topo = mesh(strip(-1, 1, 8), strip(-1, 1, 8))
    m = mirror_map(points, topo, "x")
    assert m.unpaired == 0 and shell_pairs(m, topo) == {0: 0, 1: 1}
    assert_exact_mirror(m, points, topo)


def test_a_left_eyeball_is_paired_on_the_right_one():
    left = eyeball(np.array([-2.0, 0.0, 0.0]))
    points, topo = mesh(left, mirrored(left))
    m = mirror_map(points, topo, "x")
    assert m.unpaired == 0 and shell_pairs(m, topo) == {0: 1, 1: 0}
    assert_exact_mirror(m, points, topo)


@pytest.mark.parametrize("order", [(0, 1, 2, 3), (0, 3, 2, 1), (3, 0, 2, 1), (1, 2, 3, 0)])
def test_an_eyeball_and_the_coincident_tear_film_over_it_pair_with_their_own_kind(order):
    """Every vertex's reflection lands on two coincident vertices: the other eyeball's and the
    other film's, of one size; the film's diagonals tell which is which, in any index order."""
    left = eyeball(np.array([-2.0, 0.0, 0.0]))
    shells = [left, triangulated(left), mirrored(left), mirrored(triangulated(left))]  # 0 <-> 2, 1 <-> 3
    points, topo = mesh(*(shells[k] for k in order))
    m = mirror_map(points, topo, "x")
    kind = {k: v for k, v in zip(range(4), order)}  # component -> shell
    assert m.unpaired == 0
    assert {kind[c]: kind[d] for c, d in shell_pairs(m, topo).items()} == {0: 2, 2: 0, 1: 3, 3: 1}
    assert_exact_mirror(m, points, topo)


@pytest.mark.parametrize("face_first", [True, False])
def test_halves_lying_on_a_symmetric_strip_mirror_each_other_not_the_strip(face_first):
    """A left half's reflection lands on the strip and on the right half alike (a tie by
    position): the right half, of its own shape, is its mirror; the strip is its own."""
    face, left = strip(-1, 1, 8), strip(-1, -1 + 6 / 7, 4)
    shells = [face, left, mirrored(left)] if face_first else [left, mirrored(left), face]
    points, topo = mesh(*shells)
    m = mirror_map(points, topo, "x")
    f, half, other = (0, 1, 2) if face_first else (2, 0, 1)
    assert m.unpaired == 0 and shell_pairs(m, topo) == {f: f, half: other, other: half}
    assert_exact_mirror(m, points, topo)


def test_a_shell_with_no_mirror_shell_stays_unpaired_where_its_reflection_lands_on_another():
    """A patch on the left of a strip (an eyebrow's shell): its reflection lands on the strip's
    vertices, which are the strip's own mirror; it keeps its own values."""
    points, topo = mesh(strip(-1, 1, 41, rows=21), strip(-1, -0.9, 3, rows=3, top=0.1))  # 9 of 870 without a mirror
    m = mirror_map(points, topo, "x")
    assert np.array_equal(~m.paired, topo.component == 1) and shell_pairs(m, topo) == {0: 0}
    assert_exact_mirror(m, points, topo)


# --- end to end on the full head ----------------------------------------------------------------


def symmetric_deformation(points, a, b, c):
    """A change of proportions that commutes with the reflection x -> -x (exact mirrors stay exact)."""
    x, y, _ = (points / 20.0).T
    out = points.copy()
    out[:, 0] *= 1.0 + a * y
    out[:, 1] += 20.0 * b * x**2
    out[:, 2] += 20.0 * c * np.cos(2.0 * y)
    return out


@pytest.mark.kernels
@pytest.mark.slow
@needs_head
def test_a_symmetric_synthesis_on_the_full_head_is_symmetric_at_every_vertex(head):
    """Characters of other proportions, each with a fuller left cheek of its own; a symmetric sculpt."""
    points, topo = head
    rng = np.random.default_rng(3)
    neutrals = []
    for k in range(4):
        c = symmetric_deformation(points, *rng.uniform(-0.1, 0.1, 3))
        x, y = c[:, 0] / 20.0, c[:, 1] / 20.0
        c[:, 2] += 0.3 * (k + 1) * np.exp(-((x - 0.3) ** 2 + y**2) / 0.05)
        neutrals.append(c)
    chars = CharacterSet.build([f"Head{k}" for k in range(4)], neutrals, topo)
    sculpt = symmetric_deformation(points, 0.05, -0.03, 0.02)
    diag = np.linalg.norm(np.ptp(sculpt, axis=0))
    exact = exact_mutual_mirrors(sculpt, topo, EXACT * diag)
    has = exact >= 0
    assert has.sum() > 26_500
    plain = Synthesizer(chars, compose(chars, sculpt, SynthOptions()), sculpt, SynthOptions()).neutral()
    assert np.abs(reflection(plain)[exact[has]] - plain[has]).max() > 1e-3 * diag  # without it, the cheeks show
    opts = SynthOptions(symmetry="x")
    comp = compose(chars, sculpt, opts)
    m = comp.mirror
    assert m.unpaired == 0 and np.array_equal(m.pairs[has], exact[has])
    assert np.array_equal(comp.weights, comp.weights[m.pairs]) and np.array_equal(comp.labels, comp.labels[m.pairs])
    neutral = Synthesizer(chars, comp, sculpt, opts).neutral()
    centre = neutral[:, 0].mean()
    mirrored_neutral = reflection(neutral)[m.pairs] + [2.0 * centre, 0.0, 0.0]
    assert np.abs(mirrored_neutral - neutral).max() <= 1e-12 * diag  # float rounding, at every vertex
