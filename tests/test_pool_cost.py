"""The region rounds' cost model (``compose.labelling.cost``), which the plan's time estimate adds
for the pruned search: it grows with what the rounds weigh and is nothing where there are none."""

from __future__ import annotations

from blendsynth.compose.labelling.cost import PoolCost, pool_cost, pool_seconds
from blendsynth.geometry.candidates import CANDIDATE_CHARACTERS
from blendsynth.job.estimates import search_size, time_estimate
from blendsynth.options import SynthOptions


def test_the_rounds_cost_no_less_with_every_character_and_more_with_every_sample():
    from blendsynth.geometry.regions import LIST_SETS

    ks = [CANDIDATE_CHARACTERS + 1, 10, 20, 50, 100, 200, 400]
    by_k = [pool_cost(k, 2000, points=12_000) for k in ks]
    for fewer, more in zip(by_k, by_k[1:]):
        assert more.seconds >= fewer.seconds and more.sets >= fewer.sets and more.characters >= fewer.characters
    assert all(c.sets == LIST_SETS for c in by_k)  # a region's list: at most 64 sets
    assert pool_cost(CANDIDATE_CHARACTERS + 1, 2000, set_size=2).sets < LIST_SETS  # (or as many as there are)
    by_samples = [pool_cost(50, s, points=12_000).seconds for s in (100, 500, 2000, 8000)]
    assert by_samples == sorted(by_samples) and len(set(by_samples)) == 4
    assert pool_cost(50, 2000, points=48_000).seconds > pool_cost(50, 2000, points=12_000).seconds  # its Gram matrices


def test_a_pool_never_holds_more_sets_or_characters_than_there_are():
    for k in (9, 10, 12):
        cost = pool_cost(k, 2000)
        assert cost.sets <= k * (k - 1) * (k - 2) / 6 and cost.characters <= k


def test_there_is_no_pool_where_the_search_is_exhaustive_or_the_lists_hold_every_character():
    assert pool_cost(50, 2000, pruned=False) == PoolCost()
    assert pool_cost(CANDIDATE_CHARACTERS, 2000) == PoolCost()
    assert pool_cost(50, 0) == PoolCost()
    assert pool_seconds(0, 0, 0, 12_000) == 0.0


def test_the_frame_terms_off_make_the_pool_weigh_more():
    on = pool_cost(50, 2000)
    assert pool_cost(50, 2000, transitions=False).weighed > on.weighed
    assert pool_cost(50, 2000, transitions=False, positions=False).weighed > pool_cost(50, 2000, transitions=False).weighed


def test_the_plans_time_for_the_pruned_search_holds_its_pool():
    pruned = search_size(12_000, SynthOptions(), 50)
    assert pruned.pruned
    pool = pool_cost(50, pruned.samples, pruned.set_size, 12_000).seconds
    assert pool > 0
    # the pool is the difference between the pruned estimates at K = 50 and K = 8 (no pool), beyond what K adds elsewhere
    grown = time_estimate(12_000, 50, search=pruned) - time_estimate(
        12_000, 8, search=search_size(12_000, SynthOptions(label_search="pruned"), 8)
    )
    assert grown > pool
    # the exhaustive search has none: its estimate does not change with the pool model
    exhaustive = search_size(12_000, SynthOptions(), 20)
    assert not exhaustive.pruned and pool_cost(20, exhaustive.samples, pruned=exhaustive.pruned).seconds == 0.0
