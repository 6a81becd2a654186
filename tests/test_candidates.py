"""The pruned label search (studio libraries): per-sample candidate sets, BP over label lists, Gram blocks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import procedural
from blendsynth import SynthOptions, compose
from blendsynth.errors import InputError
from blendsynth.geometry.candidates import (
    SubGram,
    candidate_characters,
    candidate_sets,
)
from blendsynth.geometry.regions import list_bp
from test_bp import tree_dp


def list_tree_dp(unary, edges, sets, alpha):
    """Exact min-sum on a tree (test_bp's dynamic programming), each node with its own label list."""

    def pairwise(child, parent):
        overlap = (sets[child][:, None, :, None] == sets[parent][None, :, None, :]).sum(axis=(2, 3))
        return alpha * 2.0 * (sets.shape[2] - overlap)

    return tree_dp(unary, edges, pairwise)


@pytest.mark.kernels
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


def four_neighbour_grid(rows, cols):
    """The edges of a rows x cols grid of samples, each joined to its right and lower neighbour."""
    at = np.arange(rows * cols).reshape(rows, cols)
    return np.concatenate([np.stack([at[:, :-1].ravel(), at[:, 1:].ravel()], 1), np.stack([at[:-1].ravel(), at[1:].ravel()], 1)])


@pytest.mark.kernels
def test_list_bp_on_a_loopy_grid_ends_at_the_same_bits_compiled_or_not(monkeypatch):
    from blendsynth.geometry import kernels

    rng = np.random.default_rng(3)
    rows, cols = 6, 7
    edges = four_neighbour_grid(rows, cols)
    chars = np.stack([rng.permutation(12)[:6] for _ in range(rows * cols)])
    sets = candidate_sets(chars, 3)
    unary = rng.random((rows * cols, sets.shape[1])) * 2
    runs = [list_bp(unary, edges, sets, chars, 0.3, max_iterations=30)]
    monkeypatch.setattr(kernels, "ENABLED", False)
    runs.append(list_bp(unary, edges, sets, chars, 0.3, max_iterations=30))
    a, b = runs
    assert np.array_equal(a.labels, b.labels) and a.energies == b.energies and a.message_updates == b.message_updates
    assert a.iterations > 1 and len(set(a.energies)) > 1  # a loopy graph that BP works on, not one pass


#: Two sets of six characters (of 1,830: the largest character 1,829) whose set codes sum c_i 1831^i
#: differ by exactly 2^64, so in 64-bit integers they wrap to one code (a hostile review).
WRAPPING_SIXES = ([0, 206, 353, 767, 899, 1154], [253, 254, 255, 256, 257, 258])


@pytest.mark.kernels
def test_list_bp_over_sets_of_six_of_1830_characters_ends_at_the_same_bits_compiled_or_not(monkeypatch):
    from blendsynth.geometry import kernels
    from blendsynth.geometry.regions import set_codes

    a, b = WRAPPING_SIXES
    assert sum((x - y) * 1831**i for i, (x, y) in enumerate(zip(a, b))) == 2**64  # the same code modulo 2^64
    chars = np.array([a + [1000], b + [1001], [1829, 1, 2, 3, 4, 5, 6]])  # 1829: the codes' base is 1831
    sets = candidate_sets(chars, 6)
    assert len(np.unique(set_codes(sets.reshape(-1, 6)))) == len(np.unique(sets.reshape(-1, 6), axis=0))  # every set its own code
    edges = np.array([[0, 1], [1, 2]])
    unary = np.full((3, 7), 0.5)
    unary[0] = 1.0
    unary[0, (sets[0] == a).all(axis=1)] = 0.0  # the first sample wants a
    unary[1, (sets[1] == b).all(axis=1)] = 0.6  # b, dearer at the second, shares no character with a
    runs = [list_bp(unary, edges, sets, chars, 0.01, max_iterations=1)]
    monkeypatch.setattr(kernels, "ENABLED", False)
    runs.append(list_bp(unary, edges, sets, chars, 0.01, max_iterations=1))
    compiled, numpy_path = runs
    assert compiled.energies == numpy_path.energies == [1.24, 1.24]  # b is never taken as shared with a
    assert compiled.message_updates == numpy_path.message_updates and np.array_equal(compiled.labels, numpy_path.labels)


@pytest.mark.kernels
@pytest.mark.parametrize("case", ["a NaN cost", "a smoothness past float32"])
def test_list_bp_with_a_nan_in_its_beliefs_is_the_same_compiled_or_not(case, monkeypatch):
    """The compiled minima skipped a NaN (a < min is false) where numpy's min() is NaN, and its
    largest change skipped one where numpy's max() is NaN (a hostile review)."""
    from blendsynth.geometry import kernels

    if kernels.get("_bp_kernel") is None:
        pytest.skip("the kernels are not built or are switched off")
    rng = np.random.default_rng(11)
    rows, cols = 4, 5
    edges = four_neighbour_grid(rows, cols)
    chars = np.stack([rng.permutation(rng.permutation(20)[:9])[:6] for _ in range(rows * cols)])
    sets = candidate_sets(chars, 3)
    unary = rng.random((rows * cols, sets.shape[1]))
    alpha = 0.3
    if case == "a NaN cost":
        unary[3, 5] = np.nan
    else:
        alpha = 1e38  # 2 alpha n_k is inf in float32, the beliefs' sums inf - inf
    with np.errstate(invalid="ignore", over="ignore"):
        runs = [list_bp(unary, edges, sets, chars, alpha)]
        monkeypatch.setattr(kernels, "ENABLED", False)
        runs.append(list_bp(unary, edges, sets, chars, alpha))
    a, b = runs
    assert np.array_equal(a.energies, b.energies, equal_nan=True) and np.array_equal(a.labels, b.labels)
    assert (a.message_updates, a.iterations) == (b.message_updates, b.iterations)


@pytest.mark.kernels
@pytest.mark.parametrize("shape, nk", [("chain", 3), ("tree", 2), ("tree", 3)])
def test_region_bp_is_exact_on_trees_and_never_ends_above_its_start(shape, nk):
    from blendsynth.geometry.candidates import _energy
    from blendsynth.geometry.regions import padded_unary, region_bp, region_lists

    rng = np.random.default_rng(nk + len(shape))
    n = 30
    if shape == "chain":
        edges = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    else:
        edges = np.stack([np.arange(1, n), rng.integers(0, np.arange(1, n))], axis=1)
    runs = [np.sort(rng.choice(9, nk, replace=False)) for _ in range(4)]
    chosen = np.array([runs[i * 4 // n] for i in range(n)])  # four runs along the node order
    lists = region_lists(chosen, edges, np.array([np.sort(rng.choice(9, nk, replace=False)) for _ in range(n)]))
    start = lists.index(chosen)
    for trial in range(3):
        unary = padded_unary(rng.random(lists.sets.shape[:2]), lists.count)
        alpha = 0.05 + 0.15 * trial
        res = region_bp(unary, edges, lists, alpha, start, max_iterations=200)
        _, want = list_tree_dp(unary, edges, lists.sets, alpha)
        assert res.energy == pytest.approx(want, rel=1e-6)
        assert res.energy == pytest.approx(_energy(unary, edges, lists.sets, alpha, res.labels), rel=1e-12)
        assert (res.labels < lists.count).all()  # never a padded label
    # on a graph with cycles BP is not exact, but the start is kept unless it finds lower
    cyc = np.concatenate([edges, np.stack([np.arange(0, n - 2, 3), np.arange(2, n, 3)], axis=1)])
    unary = padded_unary(rng.random(lists.sets.shape[:2]), lists.count)
    res = region_bp(unary, cyc, lists, 0.4, start, max_iterations=3)
    assert res.energy <= _energy(unary, cyc, lists.sets, 0.4, start) + 1e-12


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
    some = np.array([0, 2, 3])  # the same characters for every sample (the shared pool's)
    assert np.allclose(sub.shared(some), full[:, some[:, None], some[None, :]], rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def library():
    layout = procedural.face_layout(40, 40, eyeballs=True, sphere_res=6)
    params = procedural.random_params(12, seed=4)
    chars, _ = procedural.character_family(layout, params)
    rng = np.random.default_rng(2)
    sculpt = np.einsum("k,knc->nc", rng.dirichlet(np.ones(12)), chars.neutrals)
    return chars, sculpt + 0.002 * np.ptp(sculpt) * rng.normal(size=sculpt.shape)


@pytest.mark.kernels
def test_pruned_search_with_every_character_a_candidate_is_the_exhaustive_model(family):
    _, chars, _ = family  # 5 characters: each sample's 8 best are all of them
    sculpt = chars.neutrals[:3].mean(axis=0)
    full = compose(chars, sculpt, SynthOptions(label_search="exhaustive"))
    pruned = compose(chars, sculpt, SynthOptions(label_search="pruned"))
    assert pruned.report.bp_energy == pytest.approx(full.report.bp_energy, rel=1e-6)
    assert np.allclose(pruned.weights, full.weights, atol=1e-6)


@pytest.mark.kernels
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


@pytest.mark.kernels
@pytest.mark.slow
def test_the_region_rounds_lower_the_energy_and_report_the_models_energy_of_their_labelling(monkeypatch, library):
    import blendsynth.geometry.bp as bp_module
    from importlib import import_module

    pool = import_module("blendsynth.compose.labelling.pool")
    exhaustive = import_module("blendsynth.compose.labelling.exhaustive")
    chars, sculpt = library
    options = SynthOptions(label_search="pruned", compare_positions_above=float("inf"))  # one frame: the same unaries
    pooled = compose(chars, sculpt, options)
    monkeypatch.setattr(pool, "POOL_ROUNDS", 0)
    lists = compose(chars, sculpt, options)
    monkeypatch.undo()
    assert pooled.report.bp_energy < lists.report.bp_energy * (1 - 1e-3)  # the lists alone -> with the rounds
    # the energy it reports is the paper's MRF energy of the labelling it returns, with the
    # exhaustive search's unary costs of every set (sample labels read back from the result)
    seen = {}
    real_bp = exhaustive.sequential_bp

    def keep(unary, edges, space, alpha, **kw):
        seen.update(unary=unary, edges=edges, space=space, alpha=alpha)
        return real_bp(unary, edges, space, alpha, **kw)

    monkeypatch.setattr(exhaustive, "sequential_bp", keep)
    full = compose(chars, sculpt, replace(options, label_search="exhaustive"))
    sample_sets = pooled.subsets[pooled.labels[pooled.sampling.seeds]]
    ids = seen["space"].label_of(sample_sets)
    energy = bp_module.labelling_energy(seen["unary"], seen["edges"], seen["space"], seen["alpha"], ids)
    assert energy == pytest.approx(pooled.report.bp_energy, rel=1e-9)
    assert full.report.bp_energy == pytest.approx(
        bp_module.labelling_energy(
            seen["unary"],
            seen["edges"],
            seen["space"],
            seen["alpha"],
            seen["space"].label_of(full.subsets[full.labels[full.sampling.seeds]]),
        ),
        rel=1e-9,
    )


@pytest.mark.kernels
@pytest.mark.slow
def test_auto_prunes_past_the_exhaustive_limit_and_says_so(monkeypatch, library):
    import blendsynth.geometry.candidates as cands

    chars, sculpt = library
    assert not compose(chars, sculpt).report.notes  # 220 sets: exhaustive
    monkeypatch.setattr(cands, "EXHAUSTIVE_LABELS", 100)
    notes = compose(chars, sculpt).report.notes
    assert notes and "12 characters make 220 candidate sets of 3" in notes[0] and "--label-search exhaustive" in notes[0]


@pytest.mark.slow  # a pruned solve of a library
def test_a_lock_with_the_pruned_search_says_how_to_run_it(library):
    from blendsynth.compose import Lock

    chars, sculpt = library
    n = chars.topology.n_points
    full = compose(chars, sculpt, SynthOptions(label_search="exhaustive"))
    lock = Lock(
        mask=np.ones(n, dtype=bool),
        weights=full.weights,
        labels=full.labels,
        where="prev.usdc",
        characters=chars.names,
        subsets=full.subsets,
    )
    with pytest.raises(InputError, match="--lock needs the exhaustive label search .* pass --label-search exhaustive"):
        compose(chars, sculpt, SynthOptions(label_search="pruned"), locked=lock)
    again = compose(chars, sculpt, SynthOptions(label_search="exhaustive"), locked=lock)
    assert np.array_equal(again.weights, full.weights)


@pytest.mark.slow  # a warm and a cold pruned solve of a library
@pytest.mark.kernels
def test_a_warm_pruned_solve_of_an_edit_is_the_cold_one(library):
    from blendsynth.compose import Composer

    chars, sculpt = library
    options = SynthOptions(label_search="pruned", compare_positions_above=float("inf"))
    composer = Composer(chars, options)
    composer.compose(sculpt)
    edited = sculpt.copy()
    near = np.linalg.norm(sculpt - sculpt[0], axis=1) < 0.2 * np.ptp(sculpt[:, 0])
    edited[near] += 0.01 * np.ptp(sculpt)
    warm = composer.compose(edited, warm=True)
    cold = compose(chars, edited, options)
    assert 0 < warm.report.n_unary_solved < cold.report.n_unary_solved  # only the edit's samples re-fitted
    assert warm.report.bp_energy == cold.report.bp_energy
    assert np.array_equal(warm.subsets, cold.subsets) and np.array_equal(warm.labels, cold.labels)
    assert np.allclose(warm.weights, cold.weights, atol=1e-9)  # (the interpolation's factorization was updated, not made anew)


@pytest.mark.slow  # four pruned solves of the library
def test_warm_re_solves_of_an_unchanged_sculpt_are_the_cold_solve_with_the_position_term_on(library):
    from blendsynth.compose import Composer

    chars, sculpt = library
    options = SynthOptions(label_search="pruned")  # the position term on: candidates picked at a frame
    composer = Composer(chars, options)
    cold = composer.compose(sculpt)
    assert cold.report.frame_shift is not None
    for _ in range(3):  # each re-solve picks the cold solve's candidates, not the last solve's refined frame's
        warm = composer.compose(sculpt, warm=True)
        assert warm.report.bp_energy == cold.report.bp_energy and warm.report.n_unary_solved == 0
        assert np.array_equal(warm.subsets, cold.subsets) and np.array_equal(warm.labels, cold.labels)


@pytest.mark.kernels
@pytest.mark.parametrize("set_size", [1, 2, pytest.param(4, marks=pytest.mark.slow)])  # 4: the numpy fit of every face of every set
def test_the_region_rounds_run_with_any_set_size_and_keep_the_weights_convex(set_size, monkeypatch):
    from importlib import import_module

    layout = procedural.face_layout(30, 30, eyeballs=True, sphere_res=6)
    chars, _ = procedural.character_family(layout, procedural.random_params(16, seed=4))
    sculpt = np.einsum("k,knc->nc", np.random.default_rng(2).dirichlet(np.ones(16)), chars.neutrals)
    options = SynthOptions(set_size=set_size, label_search="pruned")
    comp = compose(chars, sculpt, options)
    monkeypatch.setattr(import_module("blendsynth.compose.labelling.pool"), "POOL_ROUNDS", 0)
    lists = compose(chars, sculpt, options)
    assert comp.report.bp_energy <= lists.report.bp_energy  # a round is kept only if it is lower
    assert comp.subsets.shape[1] == set_size and (np.diff(comp.subsets, axis=1) > 0).all()
    assert len(np.unique(comp.labels)) == len(comp.subsets)  # the table holds the sets used
    assert np.allclose(comp.weights.sum(axis=1), 1) and (comp.weights >= 0).all()


@pytest.mark.slow
def test_the_report_says_what_the_region_rounds_did_and_the_exhaustive_search_reports_no_pool():
    layout = procedural.face_layout(30, 30, eyeballs=True, sphere_res=6)
    chars, _ = procedural.character_family(layout, procedural.random_params(16, seed=4))
    sculpt = np.einsum("k,knc->nc", np.random.default_rng(2).dirichlet(np.ones(16)), chars.neutrals)
    pooled = compose(chars, sculpt, SynthOptions(label_search="pruned")).report
    assert pooled.pool is not None and 1 <= pooled.pool.rounds <= 4 and pooled.pool.sets > 0 and pooled.pool.seconds >= 0
    assert pooled.pool.samples == pooled.pool.rounds * pooled.n_samples and pooled.pool.fitted > 0
    assert pooled.to_dict()["pool"] == {k: float(v) for k, v in vars(pooled.pool).items()}
    assert list(pooled.to_dict()["pool"]) == ["rounds", "propagated", "samples", "weighed", "sets", "fitted", "seconds"]
    assert 1 <= pooled.pool.propagated <= pooled.pool.rounds  # the first round propagates
    exhaustive = compose(chars, sculpt, SynthOptions(label_search="exhaustive")).report
    assert exhaustive.pool is None and exhaustive.to_dict()["pool"] == {}


def _region_case(rng, nk, n=60, k=12):
    """A chain whose labelling has five runs of sets, and random best own sets."""
    edges = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    runs = [np.sort(rng.choice(k, nk, replace=False)) for _ in range(5)]
    chosen = np.array([runs[(i // 7) % 5] for i in range(n)])
    best = np.array([np.sort(rng.choice(k, nk, replace=False)) for _ in range(n)])
    return edges, chosen, best


@pytest.mark.kernels
@pytest.mark.parametrize("nk", [1, 2, 3])
def test_a_region_message_is_the_brute_force_minimum_over_the_senders_list_compiled_or_not(nk, monkeypatch):
    from blendsynth.geometry import kernels
    from blendsynth.geometry.regions import PADDING_COST, _RegionMessages, region_lists

    rng = np.random.default_rng(nk)
    edges, chosen, best = _region_case(rng, nk)
    lists = region_lists(chosen, edges, best)
    assert len(np.unique(lists.count)) > 1  # lists of several lengths: the padding is exercised
    g = _RegionMessages(edges, lists, alpha=0.3)
    pre = (rng.random((len(g.src), lists.sets.shape[1])) * 3).astype(np.float32)
    pre[np.arange(pre.shape[1])[None] >= lists.count[g.src][:, None]] = PADDING_COST
    d = np.arange(len(g.src))
    compiled = g.send(pre, d)
    monkeypatch.setattr(kernels, "ENABLED", False)
    numpy_path = _RegionMessages(edges, lists, alpha=0.3).send(pre, d)
    assert np.array_equal(compiled, numpy_path)  # the same bits
    for i in d:
        mine, theirs = lists.sets[g.dst[i]], lists.sets[g.src[i]]
        overlap = (mine[:, None, :, None] == theirs[None, :, None, :]).sum(axis=(2, 3))
        want = (pre[i][None, :] + np.float32(0.6) * (nk - overlap)).min(axis=1)
        assert np.allclose(compiled[i], want - want.min(), atol=1e-6)


def test_a_regions_list_holds_its_set_first_the_sets_between_it_and_its_neighbours_and_what_was_chosen_elsewhere():
    from itertools import combinations

    from blendsynth.geometry.regions import LIST_SETS, region_lists

    rng = np.random.default_rng(3)
    edges, chosen, best = _region_case(rng, 3)
    lists = region_lists(chosen, edges, best)
    assert lists.region.max() + 1 == 9  # the chain's runs of one set
    assert (lists.sets[:, 0] == chosen).all() and (lists.index(chosen) == 0).all()
    for s in (10, 30):  # a sample inside a run: its neighbours' sets and every set between
        held = {tuple(r) for r in lists.sets[s, : lists.count[s]].tolist()}
        for other in (chosen[s - 7], chosen[s + 7]):
            union = sorted(set(chosen[s]) | set(other))
            assert set(combinations(union, 3)) <= held
        assert {tuple(r) for r in np.unique(chosen, axis=0).tolist()} <= held  # chosen anywhere
        assert tuple(best[s]) in held
    assert lists.count.max() <= LIST_SETS and (np.diff(lists.sets, axis=2) > 0).all()


def test_another_region_round_runs_only_while_its_forecast_gain_pays_for_its_work():
    from blendsynth.compose.labelling.pool import _Worth
    from blendsynth.geometry.candidates import POOL_GAIN

    n = 1000
    work = 100 * n  # 100 (sample, set) pairs weighed or fitted per sample: the bar is 100 POOL_GAIN
    bar = 100 * POOL_GAIN
    assert not _Worth(n).another(0.0, work)  # a round that gained nothing
    assert not _Worth(n).another(0.5 * bar, work)  # a first round below the bar
    assert _Worth(n).another(2 * bar, work) and not _Worth(n).another(2 * bar, 4 * work)  # the same gain for more work
    shrinking = _Worth(n)
    assert shrinking.another(4 * bar, work)
    assert not shrinking.another(1.5 * bar, work)  # above the bar, but forecast 1.5 * 1.5 / 4 of it
    steady = _Worth(n)
    assert all(steady.another(g * bar, work) for g in (10.0, 6.0, 5.0, 4.5))  # gains that keep paying


@pytest.mark.kernels
@pytest.mark.slow
def test_the_region_rounds_do_not_depend_on_the_machines_load(monkeypatch, library):
    from importlib import import_module

    pool = import_module("blendsynth.compose.labelling.pool")
    chars, sculpt = library
    options = SynthOptions(label_search="pruned")
    quiet = compose(chars, sculpt, options).report
    clock = iter(range(0, 10**12, 10**6))  # every reading a million seconds after the last: a loaded machine

    class Loaded:
        @staticmethod
        def perf_counter() -> float:
            return float(next(clock))

    monkeypatch.setattr(pool, "time", Loaded)
    loaded = compose(chars, sculpt, options).report
    assert loaded.bp_energy == quiet.bp_energy and quiet.pool is not None and loaded.pool is not None
    assert quiet.pool.rounds >= 2  # a rule on seconds stops the loaded one after its first
    assert (loaded.pool.rounds, loaded.pool.weighed, loaded.pool.fitted) == (quiet.pool.rounds, quiet.pool.weighed, quiet.pool.fitted)
