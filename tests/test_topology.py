import numpy as np
import pytest

from blendsynth.errors import InputError
from blendsynth.geometry.topology import Topology, first_topology_difference

from conftest import grid_topology


def test_edges_of_a_quad_and_a_triangle_sharing_an_edge():
    topo = Topology.from_faces([4, 3], [0, 1, 2, 3, 1, 4, 2], 5)
    assert topo.edges.tolist() == [[0, 1], [0, 3], [1, 2], [1, 4], [2, 3], [2, 4]]
    assert topo.n_components == 1


def test_incidence_matrix_gives_edge_differences():
    topo = grid_topology(3, 4)
    x = np.random.default_rng(0).normal(size=(12, 3))
    e = topo.edges
    assert np.allclose(topo.incidence @ x, x[e[:, 1]] - x[e[:, 0]])


def test_isolated_vertices_and_separate_meshes_are_components():
    topo = Topology.from_faces([3, 3], [0, 1, 2, 4, 5, 6], 8)  # 3 and 7 are isolated
    assert topo.n_components == 4
    comp = topo.component
    assert comp[0] == comp[1] == comp[2] and comp[4] == comp[5] == comp[6]
    assert len({comp[0], comp[3], comp[4], comp[7]}) == 4


def test_degenerate_face_contributes_only_real_edges():
    topo = Topology.from_faces([4], [0, 1, 1, 2], 3)
    assert topo.edges.tolist() == [[0, 1], [0, 2], [1, 2]]


def test_face_index_out_of_range_is_named():
    with pytest.raises(InputError, match=r"face 1 uses vertex index 9, outside 0..4"):
        Topology.from_faces([3, 3], [0, 1, 2, 2, 3, 9], 5)


def test_negative_face_index_is_refused():
    with pytest.raises(InputError, match="vertex index -1"):
        Topology.from_faces([3], [0, -1, 2], 5)


def test_counts_and_indices_must_agree():
    with pytest.raises(InputError, match="add up to 7 but there are 6"):
        Topology.from_faces([4, 3], [0, 1, 2, 3, 1, 4], 5)


def test_faces_need_three_corners():
    with pytest.raises(InputError, match="face 1 has 2 corners"):
        Topology.from_faces([3, 2], [0, 1, 2, 2, 3], 5)


def test_first_difference_names_the_face():
    a = grid_topology(3, 3)
    idx = a.face_indices.copy()
    idx[5] = 8
    b = Topology.from_faces(a.face_counts, idx, 9)
    assert first_topology_difference(a, a) is None
    assert "face 1 uses vertex 8" in first_topology_difference(a, b)
    c = grid_topology(3, 4)
    assert "12 points instead of 9" in first_topology_difference(a, c)


def test_fan_triangles_average_polygon_splits():
    topo = Topology.from_faces([4, 3, 5], list(range(4)) + [4, 5, 6] + list(range(7, 12)), 12)
    tris, w = topo.triangles()
    # a quad: 4 fans of 2 triangles at 1/4; a triangle: 3 copies at 1/3; a pentagon: 5 fans of 3 at 1/5
    assert len(tris) == 8 + 3 + 15
    for face, area in ((range(0, 4), 2.0), (range(4, 7), 1.0), (range(7, 12), 3.0)):
        mask = np.isin(tris[:, 0], list(face))
        assert np.isclose(w[mask].sum(), area)  # each face counts as (m-2) triangles in total
