"""How many threads a job uses (and the machine's memory), and objects made once that several threads may ask for.

The standard library only: shared by the composition, the synthesis and the session.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Hashable
from concurrent.futures import Future
from typing import TypeVar

#: What a factorization's maker makes (``Factorizations.get`` gives it back as it was made).
T = TypeVar("T")

#: More threads than this gain nothing measurable (the shapes in flight share
#: the memory bandwidth of the triangular solves).
MAX_THREADS = 8


def machine_memory() -> float:
    """Bytes of memory this machine has."""
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def available_cpus() -> int:
    """The CPUs this process may run on (its affinity mask: a farm slot's cores), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity API (macOS, Windows)
        return max(1, os.cpu_count() or 1)


#: Below this many points a job runs on one thread unless told otherwise: below it the
#: main thread's reading, authoring and numpy steps contend with a second thread for the
#: GIL about as much as it gains; above it the factorizations in the background and two
#: shapes in flight (the per-shape blend runs without the GIL, decision 012) pay
#: (decisions 010 and 018).
THREADS_MIN_POINTS = 20_000


def thread_count(threads: int | None, n_points: int | None = None) -> int:
    """``threads`` as given (>= 1); for None the CPUs this process may use, up to
    MAX_THREADS, or 1 for a mesh of fewer than THREADS_MIN_POINTS points."""
    if threads is None:
        if n_points is not None and n_points < THREADS_MIN_POINTS:
            return 1
        return min(MAX_THREADS, available_cpus())
    if int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be a whole number >= 1, got {threads!r}")
    return int(threads)


class Factorizations:
    """Factorizations (or any costly object) made once per key, safe to share between threads.

    ``get`` returns the object under ``key``, making it with ``make`` in the
    calling thread if no one has yet (a second caller waits for the first
    instead of making it again); ``start`` begins making it in a background
    thread, so the work overlaps whatever the caller does next (SuperLU
    releases the GIL while it factorizes: the expressions' system is made
    while the sculpt is composed, the interpolation's while BP runs).
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._items: dict[Hashable, Future] = {}

    def _claim(self, key) -> tuple[Future, bool]:
        with self._lock:
            fut = self._items.get(key)
            if fut is not None:
                return fut, False
            fut = self._items[key] = Future()
            return fut, True

    @staticmethod
    def _fill(fut: Future[T], make: Callable[[], T]) -> None:
        try:
            fut.set_result(make())
        except BaseException as e:  # handed to whoever asks for it
            fut.set_exception(e)

    def get(self, key: Hashable, make: Callable[[], T]) -> T:
        fut, mine = self._claim(key)
        if mine:
            self._fill(fut, make)
        return fut.result()

    def start(self, key: Hashable, make: Callable[[], T]) -> None:
        fut, mine = self._claim(key)
        if mine:
            # not a daemon: a process that fails or is interrupted meanwhile waits for it to
            # finish instead of finalizing the interpreter under a thread still in C code
            threading.Thread(target=self._fill, args=(fut, make), name="blendsynth-factorize").start()

    def __contains__(self, key) -> bool:
        with self._lock:
            return key in self._items
