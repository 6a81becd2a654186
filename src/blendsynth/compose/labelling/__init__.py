"""The labelling strategies behind one interface (``LabelSearch.solve``), chosen from the options
in one place (``label_search``): the exhaustive search on the sequential or the synchronous
schedule (``exhaustive``), the pruned search's lists (``pruned``) and its rounds over the regions' lists (``pool``)."""

from __future__ import annotations

from ...model import CharacterSet
from ..settings import Settings
from .base import Labelling, LabellingTask, LabelSearch
from .exhaustive import Exhaustive, Sequential, Synchronous
from .pool import SharedPool
from .pruned import PrunedLists

__all__ = [
    "Exhaustive",
    "LabelSearch",
    "Labelling",
    "LabellingTask",
    "PrunedLists",
    "Sequential",
    "SharedPool",
    "Synchronous",
    "label_search",
]


def label_search(settings: Settings, characters: CharacterSet, threads: int) -> LabelSearch:
    """The search the options ask for: --label-search (the pruned search's pool only where the
    lists do not already hold every set), and the exhaustive search's BP schedule."""
    if settings.pruned:
        pooled = settings.local_space.n_characters < characters.n_characters
        return (SharedPool if pooled else PrunedLists)(settings, characters, threads)
    if settings.options.bp_schedule == "synchronous":
        return Synchronous(settings, characters, threads)
    return Sequential(settings, characters, threads)
