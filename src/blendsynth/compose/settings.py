"""What a job's options ask of the composition on one training set: the label space and its
search, whether the transition and position terms are on, and the notes that say what was
adjusted (a set larger than the training set, the pruned search chosen, a term turned off)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from ..geometry.bp import LabelSpace
from ..geometry.candidates import CANDIDATE_CHARACTERS, use_pruned
from ..geometry.frame import FRAME_APART, frame_spread
from ..model import CharacterSet
from ..options import SynthOptions


@dataclass(frozen=True)
class Settings:
    """The options as this training set takes them (``settle``)."""

    options: SynthOptions  # the job's, with the set size at most the number of characters
    space: LabelSpace  # every set of n_k characters
    local_space: LabelSpace  # the pruned search's: the sets of each sample's candidate characters
    pruned: bool  # per-sample candidate sets (geometry/candidates.py) instead of every set
    transitions: bool  # the transition term (geometry/transitions.py)
    positions: bool  # the position term (geometry/frame.py)
    notes: tuple[str, ...]  # what was adjusted, for the report


def settle(characters: CharacterSet, options: SynthOptions) -> Settings:
    """The settings of ``options`` on ``characters``; refuses the pruned search with another
    schedule than the sequential one."""
    k = characters.n_characters
    notes: list[str] = []
    if options.set_size > k:
        notes.append(f"set size {options.set_size} is more than the {k} training characters: every set holds all {k}")
        options = replace(options, set_size=k)
    space = LabelSpace(n_characters=k, set_size=options.set_size)
    pruned = use_pruned(options.label_search, space.n_labels)
    local_space = LabelSpace(n_characters=min(CANDIDATE_CHARACTERS, k), set_size=min(options.set_size, CANDIDATE_CHARACTERS, k))
    if pruned:
        refuse_set_codes(k, local_space.set_size)  # before the fits and the lists, not in the rounds after them
    if pruned and options.bp_schedule != "sequential":
        raise InputError("the pruned label search runs the sequential schedule only; use --label-search exhaustive")
    if pruned and options.label_search == "auto":
        notes.append(
            f"{k} characters make {space.n_labels:,} candidate sets of {options.set_size}: each sample "
            f"weighs the sets of its {min(CANDIDATE_CHARACTERS, k)} best-fitting characters "
            "(--label-search exhaustive weighs them all)"
        )
    transitions, positions = _frame_terms(characters, options, notes)
    return Settings(
        options=options,
        space=space,
        local_space=local_space,
        pruned=pruned,
        transitions=transitions,
        positions=positions,
        notes=tuple(notes),
    )


def refuse_set_codes(n_characters: int, set_size: int) -> None:
    """Refuse a pruned search whose region rounds' set codes ((K + 1)^n_k of them, one integer a set)
    64-bit integers do not hold, saying what does (a library's size, not a fault: 1,290 characters
    in sets of 6, 5,400 in sets of 5)."""
    base = float(n_characters + 1)
    if base**set_size >= 2.0**62:
        most = max(n for n in range(1, set_size) if base**n < 2.0**62) if base < 2.0**62 else 0
        raise InputError(
            f"{n_characters} characters in sets of {set_size} make more sets than the pruned search's 64-bit set codes "
            f"hold; use --set-size {most} or less, or fewer characters"
        )


def asked_frame_terms(options: SynthOptions, set_size: int) -> tuple[bool, bool, bool]:
    """What ``options`` ask of the frame's terms before the characters are seen (the plan's view;
    ``_frame_terms`` then weighs the characters): (the transition term: a finite cost and sets of
    ``set_size`` >= 2, the position term: a finite size, the edges descriptor it is measured
    against)."""
    return (
        bool(np.isfinite(options.transition_cost) and set_size > 1),
        bool(np.isfinite(options.compare_positions_above)),
        "edges" in options.descriptor.split("+"),
    )


def _frame_terms(characters: CharacterSet, options: SynthOptions, notes: list[str]) -> tuple[bool, bool]:
    """(transition term on, position term on): off, with a note in ``notes``, for characters
    that do not share one frame, and the position term off without the edges descriptor."""
    transitions, positions, edges = asked_frame_terms(options, options.set_size)
    if (transitions or positions) and not options.align:  # aligned characters share the sculpt's frame
        apart = frame_spread(characters.neutrals)
        if apart > FRAME_APART:
            off = [t for t, on in (("transition", transitions), ("position", positions)) if on]
            both = len(off) == 2
            transitions = positions = False
            notes.append(
                f"the training characters do not share one frame (their centres are up to {apart:.2f} of their size "
                f"from their mean), so the {' and '.join(off)} term{'s are' if both else ' is'} off: "
                f"{'they read' if both else 'it reads'} the sculpt in the characters' common frame; "
                "move them together to use it"
            )
    if positions and not edges:
        positions = False
        notes.append(
            f"--compare-positions-above is off with the {options.descriptor} descriptor: its sizes are measured against the edges term"
        )
    return transitions, positions
