"""What the pruned search's rounds over the regions' lists (``pool.py``, decision 016) are expected
to cost, known before any work: how many sets a sample weighs, over how many rounds, the
(sample, set) costs their belief propagation weighs and the fits they make, and their seconds on
this project's benchmark machine. The job's time estimate adds ``pool_cost(...).seconds``.

Every sample of a region weighs the region's list, at most ``regions.LIST_SETS`` sets (fewer only
where the library has fewer sets): so the rounds weigh about samples x 64 x rounds costs whatever
the library, and their time per cost is what differs between libraries (belief propagation needs
more iterations where characters differ region by region; the fits' share): at K = 50-200 on
bench/scaling.py's libraries, one run at 21:28 UTC, 2.7-3.5e-6 s a cost for the featured faces and
faces, 3.0e-6 for the MakeHuman heads and 4.0e-6 for the ICT identities, and the rounds 2, 2, 3 and
4 (decision 018). The plan expects the middle: 3 rounds at ``TIME_POOL_WEIGHED`` a cost (re-fitted,
lower, since the rounds keep the lists' fits and only swap after a belief propagation that found
nothing lower: decision 018's 2026-12-24 rows).

Re-fitting: ``python bench/scaling.py --only K`` (or ``'K featured'``, ``'K ict'``, ``'K anny'``)
prints each job's rounds against ``pool_cost`` and the constants fitted to the rows run.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

from ...geometry.candidates import CANDIDATE_CHARACTERS, POOL_ROUNDS
from ...geometry.regions import LIST_SETS

#: The expected rounds: each sample weighs POOL_SETS_AT_20 sets (a region's list: LIST_SETS at any
#: K, never more than the C(K, n_k) sets there are), over POOL_CHARACTERS_AT_20 characters (a
#: region's list names a few), in POOL_EXPECTED_ROUNDS rounds (at most POOL_ROUNDS; the rounds stop
#: on their forecast gain per pair of work, so the library decides: 2-3 on the faces (a round that
#: only swaps weighs a third of a list), 2 on the featured faces, 3 on the MakeHuman heads, 4 on the
#: ICT identities at K = 50-200), with POOL_FITS_PER_SET
#: fits per sample and set (the lists' fits and each round's are kept for the later rounds; 1.0-2.0
#: measured at K = 50). Sets of 3, both frame terms on.
POOL_SETS_AT_20 = float(LIST_SETS)
POOL_SETS_EXPONENT = 0.0
POOL_CHARACTERS_AT_20 = 16.6
POOL_CHARACTERS_EXPONENT = 0.0
POOL_EXPECTED_ROUNDS = 3.0
POOL_FITS_PER_SET = 1.3
#: Without the frame's terms the labelling has more boundaries, so the rounds weigh more: x
#: POOL_WITHOUT_TRANSITIONS with the transition term off, x POOL_WITHOUT_POSITIONS more with the
#: position term off too (featured faces at K = 20, measured with the shared pool: 1.7x and 1.9x).
POOL_WITHOUT_TRANSITIONS = 1.7
POOL_WITHOUT_POSITIONS = 1.13
#: Seconds per (sample, set) cost weighed in one round (its belief propagation's messages, the
#: sweeps and polish, and the regions' Gram blocks its fits need: the middle of the four libraries
#: of bench/scaling.py at K = 50-200, decision 018), per (sample, set) fitted (the compiled simplex
#: fit with the transition term; without it, TIME_POOL_FIT_PLAIN) and per point and cube of the
#: characters (the Gram matrices beyond the regions' blocks).
TIME_POOL_WEIGHED = 2.6e-6
TIME_POOL_FIT = 2.3e-7
TIME_POOL_FIT_PLAIN = 1.4e-7
TIME_POOL_GRAM = 0.8e-9


@dataclass(frozen=True)
class PoolCost:
    """The rounds' expected size and cost (``pool_cost``); all zero where there are none."""

    sets: float = 0.0  # the sets a sample weighs (a region's list)
    characters: float = 0.0  # the characters a region's list names
    rounds: float = 0.0
    weighed: float = 0.0  # (sample, set) costs the rounds weigh (their swaps and belief propagation), over every round
    fitted: float = 0.0  # (sample, set) fits made
    seconds: float = 0.0


def pool_cost(
    characters: int,
    samples: int,
    set_size: int = 3,
    points: int = 0,
    pruned: bool = True,
    transitions: bool = True,
    positions: bool = True,
) -> PoolCost:
    """The rounds a pruned search over ``characters`` characters is expected to run on
    ``samples`` samples of a mesh of ``points`` points (its Gram matrices; 0: as many as samples),
    with sets of ``set_size`` and the frame's transition and position terms on or off. No pool
    (all zero) where the search is exhaustive, or where each sample's list already holds every
    character."""
    if not pruned or characters <= CANDIDATE_CHARACTERS or samples <= 0:
        return PoolCost()
    size = min(set_size, characters)
    chars = min(float(characters), POOL_CHARACTERS_AT_20 * (characters / 20.0) ** POOL_CHARACTERS_EXPONENT)
    sets = min(float(comb(characters, size)), POOL_SETS_AT_20 * (characters / 20.0) ** POOL_SETS_EXPONENT)
    rounds = min(float(POOL_ROUNDS), POOL_EXPECTED_ROUNDS)
    terms = (1.0 if transitions else POOL_WITHOUT_TRANSITIONS) * (1.0 if positions else POOL_WITHOUT_POSITIONS)
    weighed = samples * sets * rounds * terms
    fitted = POOL_FITS_PER_SET * samples * sets * terms
    return PoolCost(
        sets=sets,
        characters=chars,
        rounds=rounds,
        weighed=weighed,
        fitted=fitted,
        seconds=pool_seconds(weighed, fitted, chars, points or samples, transitions),
    )


def pool_seconds(weighed: float, fitted: float, characters: float, points: int, transitions: bool = True) -> float:
    """Seconds of a pool that weighed ``weighed`` (sample, set) costs, fitted ``fitted`` and formed
    the Gram matrices of ``characters`` characters over ``points`` points (``pool_cost``'s model,
    also applied to a measured pool's counts by bench/scaling.py)."""
    fit = TIME_POOL_FIT if transitions else TIME_POOL_FIT_PLAIN
    return TIME_POOL_WEIGHED * weighed + fit * fitted + TIME_POOL_GRAM * points * characters**3
