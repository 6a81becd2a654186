"""Composition on the neutral (paper eq. 1-4): which characters, with which weights, where.

1. (optional) rigidly align every character to the target;
2. per-vertex quadratic forms of the chosen local descriptor;
3. resample the target into about ``samples`` surface regions and sum the
   forms over each region;
4. for every sample and every n_k-subset of characters, the exact simplex
   least squares (eq. 3) gives the unary cost;
5. loopy min-sum BP with the Hamming pairwise cost picks one subset per sample;
6. the sample weights of the chosen subsets are interpolated harmonically back
   to every vertex.

The modules, in the order a solve runs them (``composer.Composer.compose``):

- ``settings``: what the options ask of this training set (the label space and search, the
  frame's terms on or off, the notes saying what was adjusted);
- ``layout``: the training set's half, made once (descriptor bases, sampling, Gram matrices);
- ``symmetry``: --symmetry's two steps (the sculpt's symmetric part, the symmetric result);
- ``problem``: the sculpt's forms and the problems the labelling weighs;
- ``frame``: the position term's frame; ``unary``: the candidate sets' costs (eq. 3);
- ``labelling``: the strategies behind one interface (exhaustive, pruned lists, the regions' shared sets);
- ``weights``: each sample's weights and their interpolation to every vertex;
- ``lock``: --lock's mask kept; ``warm``: what a solve leaves for the next; ``report``.
"""

from __future__ import annotations

from ..geometry.frame import CONFIDENT_MISFIT, FRAME_HOLD, frame_shift
from .composer import Composer, align_characters, compose
from .layout import MASK_PENALTY, Layout
from .lock import LOCK_COST, Lock
from .problem import Forms, Problem, Transitions
from .unary import PURITY_TIE_BREAK, unary_costs, unary_parts
from .warm import WARM_START_SHARE
from .weights import SampleFit, confident_samples

__all__ = [
    "CONFIDENT_MISFIT",
    "FRAME_HOLD",
    "LOCK_COST",
    "MASK_PENALTY",
    "PURITY_TIE_BREAK",
    "WARM_START_SHARE",
    "Composer",
    "Forms",
    "Layout",
    "Lock",
    "Problem",
    "SampleFit",
    "Transitions",
    "align_characters",
    "compose",
    "confident_samples",
    "frame_shift",
    "unary_costs",
    "unary_parts",
]
