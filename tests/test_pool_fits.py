"""The region rounds' fits (``compose.labelling.pool._RegionCosts``): every missing (sample, set)
fit of a round made at once from the Gram blocks of each set's own characters, equal to the
per-region fits over each region's characters and to the exhaustive search's fits of the same
sets, each made once over all rounds and nothing kept but the fits made."""

from __future__ import annotations

import copy
from importlib import import_module
from pathlib import Path

import numpy as np
import pytest

import procedural
from blendsynth import SynthOptions, compose
from blendsynth.compose.problem import over_characters
from blendsynth.compose.unary import unary_costs
from blendsynth.geometry.candidates import PoolSpace
from blendsynth.geometry.bp import BPResult
from blendsynth.geometry.regions import PADDING_COST, region_lists, swap_labels

pool = import_module("blendsynth.compose.labelling.pool")


def _captured(set_size: int):
    """(search, task, chosen, best own sets) of a pruned composition's rounds (position and
    transition terms on), the rounds themselves not run."""
    layout = procedural.face_layout(24, 24, eyeballs=True, sphere_res=5)
    chars, _ = procedural.character_family(layout, procedural.random_params(12, seed=4))
    rng = np.random.default_rng(2)
    sculpt = np.einsum("k,knc->nc", rng.dirichlet(np.ones(12)), chars.neutrals)
    sculpt = sculpt + 0.002 * np.ptp(sculpt) * rng.normal(size=sculpt.shape)
    seen = {}

    def keep(self, task, pick, own):
        best = own[np.arange(len(task.unary)), np.argmin(task.unary, axis=1)]
        seen.update(search=self, task=task, chosen=pick.chosen.copy(), best=best, pick=copy.deepcopy(pick), own=own)
        return pick

    real = pool.SharedPool._improve
    pool.SharedPool._improve = keep
    try:
        compose(chars, sculpt, SynthOptions(label_search="pruned", set_size=set_size, samples=150))
    finally:
        pool.SharedPool._improve = real
    return seen


@pytest.fixture(scope="module", params=[2, 3])
def rounds(request):
    return _captured(request.param)


def _rounds_lists(seen, count=3, seed=0):
    """The lists of ``count`` rounds, each of the captured labelling with a tenth of the samples
    moved to other samples' best own sets (regions of one sample; new sets in each round's lists)."""
    rng = np.random.default_rng(seed)
    edges, chosen, best = seen["task"].layout.sampling.edges, seen["chosen"].copy(), seen["best"]
    out = []
    for _ in range(count):
        moved = rng.choice(len(chosen), max(1, len(chosen) // 10), replace=False)
        chosen[moved] = best[rng.choice(len(chosen), len(moved))]
        out.append(region_lists(chosen, edges, best))
    return out


def _per_region(search, task, lists):
    """(S, M) the costs the rounds made before: per region, its samples over its characters."""
    sets, region = lists.sets, lists.region
    n, m, nk = sets.shape
    real = np.arange(m)[None, :] < lists.count[:, None]
    out = np.full((n, m), PADDING_COST)
    for r in np.unique(region).tolist():
        at = np.flatnonzero(region == r)
        chars = np.unique(sets[at][real[at]])
        cand = np.broadcast_to(chars, (len(at), len(chars)))
        gram, linear, constant, moving = over_characters(task.layout, task.forms, task.target, task.problem.shift, cand, rows=at)
        keys, inv = np.unique(sets[at].reshape(-1, nk), axis=0, return_inverse=True)
        got = unary_costs(gram, linear, constant, PoolSpace(subsets=np.searchsorted(chars, keys)), threads=1, transitions=moving)
        out[at] = np.where(real[at], got[np.arange(len(at))[:, None], inv.reshape(len(at), m)], PADDING_COST)
    return out


def _exhaustive(task, lists):
    """(S, M) every sample's fits of its list's sets from its Gram matrix over every character."""
    n, k = task.forms.linear.shape
    sets = lists.sets
    real = np.arange(sets.shape[1])[None, :] < lists.count[:, None]
    every = np.broadcast_to(np.arange(k), (n, k))
    gram, linear, constant, moving = over_characters(task.layout, task.forms, task.target, task.problem.shift, every)
    keys, inv = np.unique(sets.reshape(-1, sets.shape[2]), axis=0, return_inverse=True)
    got = unary_costs(gram, linear, constant, PoolSpace(subsets=keys), threads=1, transitions=moving)
    return np.where(real, got[np.arange(n)[:, None], inv.reshape(real.shape)], PADDING_COST)


def test_the_rounds_fits_equal_the_per_region_and_the_exhaustive_fits_of_the_same_sets(rounds):
    task = rounds["task"]
    assert task.forms.moving is not None and task.layout.positions is not None and task.problem.shift is not None
    costs = pool._RegionCosts(rounds["search"], task)
    for lists in _rounds_lists(rounds, count=2):
        sizes = np.bincount(lists.region)
        assert sizes.min() == 1 and sizes.max() > 10  # regions of one sample and of many
        assert (lists.count < lists.sets.shape[1]).any()  # padded lists
        got = costs.of(lists)
        assert np.allclose(got, _per_region(rounds["search"], task, lists), rtol=1e-9, atol=0)
        assert np.allclose(got, _exhaustive(task, lists), rtol=1e-9, atol=0)


def _pairs(lists):
    """Every (sample, set) of the lists' real labels."""
    return {(s, tuple(x)) for s in range(len(lists.count)) for x in lists.sets[s, : lists.count[s]].tolist()}


def test_a_sample_set_pair_is_fitted_once_over_all_rounds_and_only_the_fits_made_are_kept(rounds):
    costs = pool._RegionCosts(rounds["search"], rounds["task"])
    first, second, _ = _rounds_lists(rounds)
    a = costs.of(first)
    assert costs.fitted == len(_pairs(first)) == len(costs.keys) == len(costs.costs)
    assert np.array_equal(costs.of(first), a) and costs.fitted == len(_pairs(first))  # nothing fitted again
    costs.of(second)
    assert costs.fitted == len(_pairs(first) | _pairs(second)) == len(costs.keys)  # only the new pairs


def test_a_samples_gram_blocks_over_other_characters_each_time_equal_its_gram_gathered(rounds):
    sub, n = rounds["task"].layout.sub_gram, len(rounds["chosen"])
    k = rounds["task"].forms.linear.shape[1]
    full = sub.block(np.broadcast_to(np.arange(k), (n, k)))
    rng = np.random.default_rng(5)
    rows = np.sort(rng.choice(n, 3 * n))  # samples repeated, and some absent
    cand = np.stack([rng.choice(k, 3, replace=False) for _ in rows])
    want = full[rows[:, None, None], cand[:, :, None], cand[:, None, :]]
    assert np.allclose(sub.block(cand, rows), want, rtol=1e-10, atol=0)
    shuffled = rng.permutation(len(rows))  # in any order
    assert np.allclose(sub.block(cand[shuffled], rows[shuffled]), want[shuffled], rtol=1e-10, atol=0)


def test_the_lists_fits_are_kept_for_the_rounds_and_only_the_sets_they_did_not_weigh_are_fitted(rounds):
    task = rounds["task"]
    seeded, fresh = pool._RegionCosts(rounds["search"], task), pool._RegionCosts(rounds["search"], task)
    seeded.seed(rounds["own"], task.unary)
    assert seeded.fitted == 0
    lists = _rounds_lists(rounds, count=1)[0]
    got, want = seeded.of(lists), fresh.of(lists)
    assert np.allclose(got, want, rtol=1e-9, atol=0)  # the same fits, from other Gram blocks
    own = {(s, tuple(x)) for s in range(len(task.unary)) for x in rounds["own"][s].tolist()}
    assert 0 < seeded.fitted == len(_pairs(lists) - own) < fresh.fitted
    rows = np.arange(len(task.unary))
    for s, m in zip(*np.nonzero(np.arange(lists.sets.shape[1])[None, :] < lists.count[:, None])):
        hit = (rounds["own"][s] == lists.sets[s, m]).all(axis=1)
        if hit.any():  # an own set's cost is the lists' own, to the bit
            assert got[s, m] == task.unary[rows[s], np.argmax(hit)]


def test_a_round_that_only_swaps_fits_only_the_swaps_sets_and_the_rest_later(rounds):
    costs = pool._RegionCosts(rounds["search"], rounds["task"])
    lists = _rounds_lists(rounds, count=1)[0]
    only = swap_labels(lists)
    real = np.arange(lists.sets.shape[1])[None, :] < lists.count[:, None]
    got = costs.of(lists, only)
    assert (got[~only] == PADDING_COST).all() and (got[only] < PADDING_COST).all()
    swaps = {(s, tuple(lists.sets[s, m])) for s, m in zip(*np.nonzero(only & real))}
    assert costs.fitted == len(swaps) < len(_pairs(lists))
    every = costs.of(lists)
    assert costs.fitted == len(_pairs(lists)) and np.array_equal(every[only], got[only])


def _run_rounds(rounds, monkeypatch, bp_gains: bool):
    """The captured rounds run with a stand-in belief propagation that keeps its start (the swaps)
    at an energy a little below theirs (``bp_gains``) or at theirs; returns the pool's figures, the
    rounds that called it and, per round, the pairs weighed, its list's real pairs and their swaps.
    Checks that only the pairs the lists did not weigh were fitted."""
    calls, weighed, pairs = [], [], set()
    real_of = pool._RegionCosts.of

    def bp(unary, edges, lists, alpha, start, **kw):
        calls.append(len(weighed) - 1)  # the round whose lists were just weighed
        e = pool._energy(unary, edges, lists.sets, alpha, start) * (1.0 - 1e-6 * bp_gains)
        return BPResult(labels=start, energy=e, energies=[e, e], iterations=7, converged=False, stop_reason="max_iterations")

    def of(self, lists, only=None):
        out = real_of(self, lists, only)
        real = np.arange(lists.sets.shape[1])[None, :] < lists.count[:, None]
        weighed.append((int((out < PADDING_COST).sum()), int(real.sum()), int((real & swap_labels(lists)).sum())))
        pairs.update((s, tuple(lists.sets[s, m])) for s, m in zip(*np.nonzero(out < PADDING_COST)))
        return out

    monkeypatch.setattr(pool, "region_bp", bp)
    monkeypatch.setattr(pool._RegionCosts, "of", of)
    monkeypatch.setattr(pool, "POOL_GAIN", 0.0)  # every round the limit allows
    pick = rounds["search"]._improve(rounds["task"], copy.deepcopy(rounds["pick"]), rounds["own"])
    own = {(s, tuple(x)) for s in range(len(rounds["own"])) for x in rounds["own"][s].tolist()}
    assert pick.pool.fitted == len(pairs - own) < len(pairs)
    # the report's belief propagation is the last that ran: its iterations and its stop, whatever swapped after
    assert pick.iterations == rounds["pick"].iterations + 7 * len(calls) and pick.last.stop_reason == "max_iterations"
    assert len(pick.energies) == len(rounds["pick"].energies) + len(calls)  # its iterations' energies alone
    return pick.pool, calls, weighed


def test_after_a_round_whose_belief_propagation_ends_no_lower_than_the_swaps_the_next_only_swaps(rounds, monkeypatch):
    stats, calls, weighed = _run_rounds(rounds, monkeypatch, bp_gains=False)
    assert stats.rounds >= 3 and calls == list(range(0, stats.rounds, 2)) == list(range(0, 2 * stats.propagated - 1, 2))
    for r, (w, real, swaps) in enumerate(weighed):  # the rounds that swap only weigh the swaps' sets alone
        assert w == (real if r in calls else swaps) and swaps < real
    assert sum(w for w, _, _ in weighed) == stats.weighed


def test_rounds_whose_belief_propagation_lowers_the_energy_go_on_propagating(rounds, monkeypatch):
    stats, calls, weighed = _run_rounds(rounds, monkeypatch, bp_gains=True)
    assert stats.rounds >= 3 and stats.propagated == stats.rounds and calls == list(range(stats.rounds))
    assert all(w == real for w, real, _ in weighed)


def test_sets_too_many_for_64_bit_codes_are_refused_by_name(rounds):
    costs = pool._RegionCosts(rounds["search"], rounds["task"])
    lists = _rounds_lists(rounds, count=1)[0]
    costs.base = 2**32  # as if the library held 2^32 - 1 characters
    with pytest.raises(ValueError, match=f"{2**32 - 1} characters in sets of {lists.sets.shape[2]}"):
        costs.of(lists)


def _huge_library(k: int):
    """``k`` characters on a small face (36 points) and a blend of them (the rounds' set codes are
    (k + 1)^n_k: past 2^62 from k = 1,290 in sets of 6)."""
    layout = procedural.face_layout(6, 6, eyeballs=False)
    params = procedural.random_params(k, seed=1)
    points = np.stack([procedural.character_points(layout, p) for p in params])
    sculpt = np.einsum("k,knc->nc", np.random.default_rng(0).dirichlet(np.ones(k)), points)
    return layout, points, sculpt


@pytest.mark.slow  # 1,300 characters
def test_a_library_too_large_for_the_rounds_set_codes_is_refused_with_what_to_do_before_the_first_step(monkeypatch):
    from blendsynth.compose.labelling import pruned
    from blendsynth.errors import InputError
    from blendsynth.model import CharacterSet

    def first_step(*args, **kwargs):
        raise AssertionError("the first step ran before the refusal")

    monkeypatch.setattr(pruned, "list_bp", first_step)  # refused as the search is settled, not after its lists
    layout, points, sculpt = _huge_library(1300)
    chars = CharacterSet.build([f"c{k}" for k in range(len(points))], list(points), layout.topology)
    with pytest.raises(InputError, match=r"^1300 characters in sets of 6 .* use --set-size 5 or less, or fewer characters$"):
        compose(chars, sculpt, SynthOptions(set_size=6, samples=40))


@pytest.mark.slow  # 1,300 stages written and read
def test_the_command_line_refuses_a_library_too_large_for_the_rounds_in_one_line_and_writes_nothing(tmp_path):
    from usd_helpers import one_mesh_stage, run_cli

    layout, points, sculpt = _huge_library(1300)
    training = [one_mesh_stage(tmp_path / f"c{k}.usda", f"c{k}", layout.topology, {None: p}) for k, p in enumerate(points)]
    target = one_mesh_stage(tmp_path / "sculpt.usda", "sculpt", layout.topology, {None: sculpt})
    before = {p: Path(p).read_bytes() for p in (target, training[0])}
    out = tmp_path / "out" / "New.usdc"
    res = run_cli(
        "synth", "--target", target, "--training", *training, "--output", str(out), "--set-size", "6", "--samples", "40", "--quiet"
    )
    assert res.returncode == 1, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "1300 characters in sets of 6" in lines[0] and "use --set-size 5 or less" in lines[0], lines
    assert "internal error" not in res.stderr and "Traceback" not in res.stderr
    assert not out.exists() and all(Path(p).read_bytes() == b for p, b in before.items())
