"""The frame of the position term (geometry/frame.py): where the sculpt lies among the characters.
A warm solve keeps the last solve's frame while the sculpt does not move it; otherwise the
frame is refined afresh from ``frame_shift``'s start."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..geometry.frame import frame_shift, refined_frame
from .layout import Layout
from .problem import Problem
from .unary import fits


def start_frame(layout: Layout, held: np.ndarray | None, target: np.ndarray, neutrals: np.ndarray) -> np.ndarray | None:
    """The frame the pruned search picks its candidates at: ``frame_shift``'s, as a cold solve
    picks them, or the last solve's pick (``held``) where this sculpt's start is within the
    term's hold of it (an edit that leaves the frame: the same candidates, so the samples it did
    not touch keep their fits); None without the position term. So a warm solve of an unchanged
    sculpt picks the cold solve's candidates (picking them at the last solve's refined frame
    instead moved each re-solve's labelling: 3.947, 3.837, 3.907 on a K = 30 case)."""
    if layout.positions is None:
        return None
    start = frame_shift(target, neutrals)
    if held is not None and np.abs(start - held).max() <= layout.positions.hold:
        return held
    return start


def at_frame(
    layout: Layout,
    problem: Problem,
    target: np.ndarray,
    neutrals: np.ndarray,
    held: np.ndarray | None,
    confidence: float,
    threads: int,
) -> Problem:
    """The problems with the position term at the frame: ``held`` (the last solve's) kept unless
    one round from it moves it by more than the term's hold (the sculpt moved it), else refined
    afresh. Without the position term, ``problem`` as it is."""
    pos = layout.positions
    if pos is None:
        return problem
    if problem.cand is not None:
        pos = pos.over(problem.cand)
    gram, linear, constant, moving, space = problem.gram, problem.linear, problem.constant, problem.moving, problem.space

    def frame(start: np.ndarray, rounds: int = 0) -> np.ndarray:
        return refined_frame(
            pos,
            gram,
            linear,
            constant,
            moving,
            target,
            start,
            fits(space, threads),
            space.subsets,
            confidence,
            layout.constrained,
            rounds=rounds,
        )

    # the costs' unit is the characters' (fixed): samples whose forms did not change
    # keep their unary exactly, so a warm solve fits only the samples an edit touched
    shift = None
    if held is not None:  # the last frame, kept unless one round from it moves it (the sculpt moved it)
        if np.abs(frame(held, rounds=1) - held).max() <= pos.hold:
            shift = held
    if shift is None:  # a cold solve's, or a warm one's whose sculpt moved the frame
        shift = frame(frame_shift(target, neutrals))
    linear, constant = pos.with_frame(linear, constant, pos.sculpt_means(target, shift))
    return replace(problem, linear=linear, constant=constant, shift=shift)
