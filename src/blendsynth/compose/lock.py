"""A lock (--lock PREVIOUS --lock-mask IMAGE): a previous result kept inside a mask. Samples wholly
inside it keep their label in the labelling (``locked_unary``), its vertices seed the
interpolation, and its region keeps the previous weights and labels bit for bit (``keep_locked``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geometry.sampling import Sampling
from ..model import SolverReport

#: Cost added to every other label of a sample wholly inside a lock mask (in units of
#: the characters' mean detail energy: far above any unary or smoothness cost).
LOCK_COST = 1e6


@dataclass(frozen=True, kw_only=True)
class Lock:
    """A previous result to keep inside a mask.

    mask : (n,) bool, the vertices kept
    weights : (n, K) the previous result's weights (as read back from its stage)
    labels : (n,) its labels (rows of the label table)
    where : names the previous result in messages
    characters : its characters, in column order
    subsets : its label table
    """

    mask: np.ndarray
    weights: np.ndarray
    labels: np.ndarray
    where: str
    characters: tuple[str, ...]
    subsets: np.ndarray

    def inside(self, sampling: Sampling) -> np.ndarray:
        """(S,) how many of each sample's region's vertices the mask keeps."""
        return np.bincount(sampling.region, weights=self.mask.astype(np.float64), minlength=sampling.n_samples)

    def check(self, n_points: int, characters: Sequence[str], subsets: np.ndarray) -> None:
        if tuple(self.characters) != tuple(characters):
            raise InputError(
                f"{self.where}: the locked result was made from characters {', '.join(self.characters)}; "
                f"this job's are {', '.join(characters)}; lock a result of the same training set"
            )
        if self.subsets.shape != subsets.shape or not np.array_equal(self.subsets, subsets):
            raise InputError(
                f"{self.where}: the locked result used candidate sets of {self.subsets.shape[1]} characters; "
                f"this job uses {subsets.shape[1]} (--set-size must match)"
            )
        if self.mask.shape != (n_points,) or self.weights.shape[0] != n_points:
            raise InputError(f"{self.where}: the locked result has {self.weights.shape[0]} points; this job has {n_points}")


def locked_unary(locked: Lock, sampling: Sampling, n_labels: int, unary: np.ndarray) -> np.ndarray:
    """The unary costs (S, L) with every other label of a sample wholly inside the mask made
    ``LOCK_COST`` dearer than its previous one (the most common among its vertices)."""
    whole = np.flatnonzero(locked.inside(sampling) == np.bincount(sampling.region, minlength=sampling.n_samples))
    if not whole.size:
        return unary
    counts = np.zeros((sampling.n_samples, n_labels))
    lm = locked.mask
    np.add.at(counts, (sampling.region[lm], locked.labels[lm]), 1.0)
    keep_label = counts[whole].argmax(axis=1)
    out = unary.copy()
    out[whole] += LOCK_COST
    out[whole, keep_label] -= LOCK_COST
    return out


def keep_locked(locked: Lock, labels: np.ndarray, weights: np.ndarray, report: SolverReport) -> None:
    """The mask's vertices take the previous result's weights and labels, in place (the
    projection onto the simplex only touched rounding)."""
    weights[locked.mask] = locked.weights[locked.mask]
    labels[locked.mask] = locked.labels[locked.mask]
    report.n_locked_vertices = int(locked.mask.sum())
