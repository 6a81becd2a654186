"""The pruned label search (studio libraries): per-sample candidate sets, BP over label lists, Gram blocks."""

from __future__ import annotations

import numpy as np
import pytest

import procedural
from blendsynth import SynthOptions, compose
from blendsynth.errors import InputError
from blendsynth.geometry.candidates import SubGram, candidate_characters, candidate_sets, list_bp
from test_bp import tree_dp


def list_tree_dp(unary, edges, sets, alpha):
    """Exact min-sum on a tree (test_bp's dynamic programming), each node with its own label list."""

    def pairwise(child, parent):
        overlap = (sets[child][:, None, :, None] == sets[parent][None, :, None, :]).sum(axis=(2, 3))
        return alpha * 2.0 * (sets.shape[2] - overlap)

    return tree_dp(unary, edges, pairwise)


@pytest.mark.parametrize("shape, k, t, nk", [("chain", 9, 5, 3), ("tree", 12, 6, 2), ("tree", 7, 7, 3), ("chain", 10, 4, 1)])
def test_list_bp_is_exact_on_trees_with_each_node_its_own_characters(shape, k, t, nk):
    rng = np.random.default_rng(k + t + nk)
    n = 30
    if shape == "chain":
        edges = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    else:
        edges = np.stack([np.arange(1, n), rng.integers(0, np.arange(1, n))], axis=1)
    chars = np.stack([rng.permutation(k)[:t] for _ in range(n)])  # each node's own characters, best first
    sets = candidate_sets(chars, nk)
    for trial in range(3):
        unary = rng.random((n, sets.shape[1]))
        alpha = 0.05 + 0.15 * trial
        res = list_bp(unary, edges, sets, chars, alpha, max_iterations=200)
        _, want = list_tree_dp(unary, edges, sets, alpha)
        assert res.energy == pytest.approx(want, rel=1e-6)
        assert res.converged


def test_the_candidates_are_each_samples_best_characters_ranked_with_its_neighbours():
    single = np.array([[0.0, 5.0, 1.0, 9.0], [9.0, 0.0, 8.0, 1.0], [3.0, 3.0, 0.0, 3.0]])
    alone = candidate_characters(single, np.zeros((0, 2), dtype=np.int64), 2)
    assert alone.tolist() == [[0, 2], [1, 3], [2, 0]]
    together = candidate_characters(single, np.array([[0, 1]]), 2)  # 0 and 1 rank on their sum
    assert together.tolist() == [[1, 0], [1, 0], [2, 0]]
    sets = candidate_sets(np.array([[3, 0, 2]]), 2)
    assert sets.tolist() == [[[0, 3], [2, 3], [0, 2]]]  # combinations of the ranked list, each sorted


def test_gram_blocks_equal_the_full_gram_matrices_gathered(face, family):
    from blendsynth.geometry.descriptors import aggregate_gram, descriptor_bases, region_operators
    from blendsynth.geometry.sampling import sample_surface

    _, chars, _ = family
    bases = descriptor_bases("edges+uniform", chars.neutrals, chars.topology)
    sampling = sample_surface(chars.neutrals.mean(axis=0), chars.topology, 200)
    ops = region_operators(bases, sampling.mean_operator())
    scales = [b.scale for b in bases]
    full = sum(aggregate_gram(b, op) / sc for b, op, sc in zip(bases, ops, scales))
    sub = SubGram(bases, ops, scales)
    assert np.allclose(sub.diagonal(), np.diagonal(full, axis1=1, axis2=2), rtol=1e-12, atol=1e-12)
    rng = np.random.default_rng(1)
    cand = np.stack([rng.permutation(chars.n_characters)[:3] for _ in range(full.shape[0])])
    r = np.arange(len(cand))[:, None, None]
    assert np.allclose(sub.block(cand), full[r, cand[:, :, None], cand[:, None, :]], rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def library():
    layout = procedural.face_layout(40, 40, eyeballs=True, sphere_res=6)
    params = procedural.random_params(12, seed=4)
    chars, _ = procedural.character_family(layout, params)
    rng = np.random.default_rng(2)
    sculpt = np.einsum("k,knc->nc", rng.dirichlet(np.ones(12)), chars.neutrals)
    return chars, sculpt + 0.002 * np.ptp(sculpt) * rng.normal(size=sculpt.shape)


def test_pruned_search_with_every_character_a_candidate_is_the_exhaustive_model(family):
    _, chars, _ = family  # 5 characters: each sample's 8 best are all of them
    sculpt = chars.neutrals[:3].mean(axis=0)
    full = compose(chars, sculpt, SynthOptions(label_search="exhaustive"))
    pruned = compose(chars, sculpt, SynthOptions(label_search="pruned"))
    assert pruned.report.bp_energy == pytest.approx(full.report.bp_energy, rel=1e-6)
    assert np.allclose(pruned.weights, full.weights, atol=1e-6)


@pytest.mark.slow
def test_pruned_search_on_a_library_is_as_good_and_keeps_only_the_sets_chosen(library):
    chars, sculpt = library
    full = compose(chars, sculpt, SynthOptions(label_search="exhaustive"))
    pruned = compose(chars, sculpt, SynthOptions(label_search="pruned"))
    assert pruned.report.bp_energy <= full.report.bp_energy * 1.01
    assert np.allclose(pruned.weights.sum(axis=1), 1) and (pruned.weights >= 0).all()
    assert pruned.subsets.shape[1] == 3 and len(pruned.subsets) < 220  # only the sets chosen, not C(12, 3)
    assert pruned.labels.max() < len(pruned.subsets) and (np.diff(pruned.subsets, axis=1) > 0).all()
    target_is_character = compose(chars, chars.neutrals[4], SynthOptions(label_search="pruned"))
    assert np.allclose(target_is_character.weights[:, 4], 1, atol=1e-6)  # a character is reproduced


@pytest.mark.slow
def test_auto_prunes_past_the_exhaustive_limit_and_says_so(monkeypatch, library):
    import blendsynth.geometry.candidates as cands

    chars, sculpt = library
    assert not compose(chars, sculpt).report.notes  # 220 sets: exhaustive
    monkeypatch.setattr(cands, "EXHAUSTIVE_LABELS", 100)
    notes = compose(chars, sculpt).report.notes
    assert notes and "12 characters make 220 candidate sets of 3" in notes[0] and "--label-search exhaustive" in notes[0]


def test_a_lock_with_the_pruned_search_says_how_to_run_it(library):
    from blendsynth.compose import Lock

    chars, sculpt = library
    n = chars.topology.n_points
    full = compose(chars, sculpt, SynthOptions(label_search="exhaustive"))
    lock = Lock(np.ones(n, dtype=bool), full.weights, full.labels, "prev.usdc", chars.names, full.subsets)
    with pytest.raises(InputError, match="--lock needs the exhaustive label search .* pass --label-search exhaustive"):
        compose(chars, sculpt, SynthOptions(label_search="pruned"), locked=lock)
    again = compose(chars, sculpt, SynthOptions(label_search="exhaustive"), locked=lock)
    assert np.array_equal(again.weights, full.weights)
