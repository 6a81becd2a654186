"""What the pruned search's shared pool (``pool.py``, decision 016) is expected to cost, known
before any work: how many sets it holds over how many characters, how many rounds it runs, the
(sample, set) costs its belief propagation weighs and the fits it makes, and their seconds on
this project's benchmark machine. The job's time estimate adds ``pool_cost(...).seconds``.

The pool's size is set by the labelling's boundaries (every set between two neighbours'
different sets), which depend on the library as much as on K: at 12k points and K = 20 / 50 /
100, bench/scaling.py's faces hold 113 / 222 / 376 sets, its featured faces 165 / 271 / 442, the
ICT identities 552 / 1,907 / 3,086 (4,964 at K = 200), MakeHuman heads 560 / 6,560 at K = 20 /
50 (decision 018). The expected pool is the middle of the first three (a log-log fit of their
pools), so a library like the faces runs faster than planned and one like the ICT identities or
the MakeHuman heads slower (the pool's seconds 0.15-0.5x and 2-17x the plan's).

Re-fitting: ``python bench/scaling.py --only K`` (or ``'K featured'``, ``'K ict'``, ``'K anny'``)
prints each job's pool against ``pool_cost`` and the constants fitted to the rows run.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

from ...geometry.candidates import CANDIDATE_CHARACTERS, POOL_ROUNDS

#: The expected pool: POOL_SETS_AT_20 sets at K = 20 characters, growing as K^POOL_SETS_EXPONENT
#: (and never more than the C(K, n_k) sets there are), over POOL_CHARACTERS_AT_20 characters
#: growing as K^POOL_CHARACTERS_EXPONENT (at most K), in POOL_EXPECTED_ROUNDS rounds (at most
#: POOL_ROUNDS), each weighing every sample against every set; POOL_FITS_PER_SET fits per sample
#: and set of the largest pool (a set's fit is kept for the later rounds, so only the sets new
#: to a round are fitted). Fitted (log-log) to bench/scaling.py's faces, featured faces and ICT
#: identities at K = 20-200, the middle of their pools (sets of 3, both frame terms on; decision 018).
POOL_SETS_AT_20 = 230.0
POOL_SETS_EXPONENT = 0.73
POOL_CHARACTERS_AT_20 = 16.6
POOL_CHARACTERS_EXPONENT = 0.55
POOL_EXPECTED_ROUNDS = 2.5
POOL_FITS_PER_SET = 1.2
#: Without the frame's terms the labelling has more boundaries, so the pool weighs more: x
#: POOL_WITHOUT_TRANSITIONS with the transition term off, x POOL_WITHOUT_POSITIONS more with the
#: position term off too (featured faces at K = 20: 1.7x and 1.9x the (sample, set) costs).
POOL_WITHOUT_TRANSITIONS = 1.7
POOL_WITHOUT_POSITIONS = 1.13
#: Seconds per (sample, set) cost weighed in one round (its belief propagation's messages and
#: polish), per (sample, set) fitted (the compiled simplex fit with the transition term;
#: without it, TIME_POOL_FIT_PLAIN) and per point and cube of the pool's characters (its Gram
#: matrices: their products per site, summed over the regions): each held within 0.8-1.25x
#: over 13 pools measured (CPU seconds, decision 018); the Gram's 1.8x at 163 characters (ICT,
#: K = 200), where it grows faster than C^3.
TIME_POOL_WEIGHED = 1.0e-6
TIME_POOL_FIT = 3.9e-7
TIME_POOL_FIT_PLAIN = 2.5e-7
TIME_POOL_GRAM = 1.4e-9


@dataclass(frozen=True)
class PoolCost:
    """The shared pool's expected size and cost (``pool_cost``); all zero where there is no pool."""

    sets: float = 0.0  # the largest pool of a round
    characters: float = 0.0  # the characters the pools use
    rounds: float = 0.0
    weighed: float = 0.0  # (sample, set) costs belief propagation weighs, over every round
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
    """The shared pool a pruned search over ``characters`` characters is expected to build on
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
