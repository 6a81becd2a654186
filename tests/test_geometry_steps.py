"""Sampling, interpolation, integration and alignment on small meshes."""

import numpy as np
import pytest

from blendsynth.geometry.align import apply_rigid, rigid_fit
from blendsynth.geometry.integrate import Integrator
from blendsynth.geometry.interpolate import HarmonicInterpolator
from blendsynth.geometry.sampling import sample_surface
from procedural import character_points, random_params

from conftest import grid_points, grid_topology


def slit_rows(face):
    """Vertex ids of the upper lip (originals on the slit row) and the lower lip (copies)."""
    lower = np.flatnonzero(face.lower_lip)
    uv = face.uv
    upper = np.flatnonzero(~face.lower_lip & (np.abs(uv[:, 1] - face.mouth_v) < 1e-9) & (np.abs(uv[:, 0]) < 0.3))
    return upper, lower


def interpolate_weights(topology, seeds, weights):
    """The harmonic extension of convex weight rows, projected back onto the simplex (as the composition makes it)."""
    return HarmonicInterpolator(topology, seeds).weights(weights)


def test_small_meshes_use_every_vertex_as_a_sample(face):
    s = sample_surface(character_points(face, random_params(1)[0]), face.topology, 10_000)
    assert s.n_samples == face.topology.n_points
    assert np.array_equal(s.region, np.arange(face.topology.n_points))


def test_samples_cover_every_component_and_follow_the_surface(face):
    topo = face.topology
    pts = character_points(face, random_params(1, seed=4)[0])
    s = sample_surface(pts, topo, 150)
    assert 100 <= s.n_samples <= 200
    assert np.array_equal(np.unique(topo.component[s.seeds]), np.arange(topo.n_components))
    assert np.all(s.region[s.seeds] == np.arange(s.n_samples))
    # a region never spans two components, and the sample graph joins touching regions only
    assert np.all(topo.component[s.seeds][s.region] == topo.component)
    e = topo.edges
    touching = {tuple(sorted(p)) for p in zip(s.region[e[:, 0]], s.region[e[:, 1]]) if p[0] != p[1]}
    assert touching == {tuple(p) for p in s.edges.tolist()}


def test_lips_that_touch_in_space_get_samples_of_their_own(face):
    topo = face.topology
    pts = character_points(face, random_params(1, seed=4)[0])
    s = sample_surface(pts, topo, 200)
    upper, lower = slit_rows(face)
    assert not set(s.region[upper]) & set(s.region[lower])


def test_harmonic_interpolation_keeps_rows_convex_and_seed_values():
    topo = grid_topology(8, 8)
    rng = np.random.default_rng(0)
    seeds = np.array([0, 7, 56, 63, 27])
    w = rng.dirichlet(np.ones(3), size=len(seeds))
    out = interpolate_weights(topo, seeds, w)
    assert np.allclose(out[seeds], w)
    assert np.all(out >= 0) and np.allclose(out.sum(axis=1), 1)


def test_interpolation_does_not_cross_a_slit(face):
    upper, lower = slit_rows(face)
    topo = face.topology
    above = face.uv[:, 1] > face.mouth_v + 1e-9
    below = (face.uv[:, 1] < face.mouth_v - 1e-9) | face.lower_lip
    seeds = np.concatenate([np.flatnonzero(above)[::7], np.flatnonzero(below)[::7]])
    n_face = len(face.uv)
    seeds = np.concatenate([seeds, [n_face, topo.n_points - 1]])  # one per eyeball
    vals = np.zeros((len(seeds), 2))
    vals[:, 0] = np.isin(seeds, np.flatnonzero(above))
    vals[:, 1] = 1 - vals[:, 0]
    out = interpolate_weights(topo, seeds, vals)
    # the middle of each lip is far (along the surface) from the other side's seeds
    mid = slice(len(upper) // 3, 2 * len(upper) // 3)
    assert out[upper[mid], 0].min() > 0.7
    assert out[lower[mid], 1].min() > 0.7


@pytest.mark.parametrize("screen", [0.0, 0.5])
def test_integrating_exact_edge_vectors_reproduces_the_shape(face, screen):
    topo = face.topology
    pts = character_points(face, random_params(1, seed=2)[0])
    integ = Integrator(topo, screen)
    edges = topo.incidence @ pts
    if screen:
        out = integ.solve(edges, guide=pts)
    else:
        out = integ.solve(edges, means=integ.component_means(pts))
    assert np.allclose(out, pts, atol=1e-9)


def test_screened_integration_keeps_each_components_mean_at_the_guides(face):
    topo = face.topology
    rng = np.random.default_rng(1)
    integ = Integrator(topo, 0.3)
    guide = rng.normal(size=(topo.n_points, 3))
    out = integ.solve(rng.normal(size=(topo.n_edges, 3)), guide=guide)
    assert np.allclose(integ.component_means(out), integ.component_means(guide))


def test_rigid_fit_recovers_a_rotation_and_translation():
    pts = grid_points(5, 5)
    angle = 0.7
    r = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    moved = apply_rigid(pts, r, np.array([3.0, -1.0, 2.0]))
    rr, t = rigid_fit(pts, moved)
    assert np.allclose(rr, r) and np.allclose(apply_rigid(pts, rr, t), moved)
    assert np.isclose(np.linalg.det(rr), 1)


def test_reseeded_interpolation_is_the_fresh_one():
    from conftest import grid_topology
    from blendsynth.geometry.interpolate import RESEED_MAX_CHANGE, HarmonicInterpolator

    topo = grid_topology(25, 25)
    rng = np.random.default_rng(4)
    seeds = np.sort(rng.choice(topo.n_points, 50, replace=False))
    base = HarmonicInterpolator(topo, seeds)
    assert base.reseeded(seeds) is base
    others = np.setdiff1d(np.arange(topo.n_points), seeds)
    for removed, added in ((0, 1), (1, 0), (3, 4), (5, 0), (0, 6)):
        new = set(seeds.tolist()) - set(rng.choice(seeds, removed, replace=False).tolist())
        new = np.array(sorted(new | set(rng.choice(others, added, replace=False).tolist())))
        values = rng.random((len(new), 3))
        fast = base.reseeded(new)
        assert fast is not None and fast is not base
        assert np.abs(fast.extend(values) - HarmonicInterpolator(topo, new).extend(values)).max() < 1e-12
        assert np.array_equal(fast.extend(values)[new], values)
        assert fast.reseeded(seeds) is base  # updates are always relative to the factorized seeds
        again = base.reseeded(new)  # a second update of the same seeds takes its columns from the memo
        assert np.abs(again.extend(values) - fast.extend(values)).max() < 1e-12
        cold = base.reseeded(new, memo=False)
        assert np.abs(cold.extend(values) - HarmonicInterpolator(topo, new).extend(values)).max() < 1e-12
    assert base._responses  # the warm updates kept their columns
    many = np.sort(rng.choice(topo.n_points, 50 + RESEED_MAX_CHANGE + 1, replace=False))
    assert base.reseeded(many) is None


def test_a_far_outlier_point_still_samples_the_surface(face, monkeypatch):
    # voxel ids come from one int64 key per voxel; a point 1e15 away would overflow it,
    # so there the rows themselves are sorted (np.unique over axis 0)
    import blendsynth.geometry.sampling as sampling

    pts = character_points(face, random_params(1, seed=4)[0])
    far = pts.copy()
    far[0] += 1e15
    by_rows = []
    unique = np.unique
    monkeypatch.setattr(sampling.np, "unique", lambda a, *args, **kw: (by_rows.append(kw.get("axis")), unique(a, *args, **kw))[1])
    s = sample_surface(far, face.topology, 150)
    assert 0 in by_rows
    assert s.n_samples > 0 and (s.region >= 0).all() and s.region.max() < s.n_samples
    by_rows.clear()
    sample_surface(pts, face.topology, 150)
    assert 0 not in by_rows  # the usual case: the one-integer key
