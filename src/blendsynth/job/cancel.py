"""A job's cancel token: ``Cancel``, handed to ``synth_stages``/``run_job`` by a host that runs the job
on a worker thread (Blender's Synthesize and Publish: Esc), set from any thread.

The job checks it between its steps (read, compose, synthesize, write, and once more just before its
outputs are committed) and inside its long loops through the progress path (every progress call of
the reader, the composer and the per-shape synthesis checks it first), and raises ``Cancelled``
there; the job's ``OutputSet`` then leaves every destination as it was (all or nothing).
"""

from __future__ import annotations

import threading

from ..errors import BlendsynthError
from ..log import Progress

#: what a cancelled job says (Blender's report area shows it as a warning)
CANCELLED_TEXT = "cancelled: nothing written"


class Cancelled(BlendsynthError):
    """The job was cancelled (``Cancel.cancel``): nothing was written."""


class Cancel:
    """A cancel token: ``cancel()`` from any thread, ``cancelled`` to look, ``check()`` to stop there."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def cancel(self) -> None:
        self._event.set()

    @property
    def cancelled(self) -> bool:
        return self._event.is_set()

    def check(self) -> None:
        """Raise ``Cancelled`` once ``cancel()`` was called."""
        if self._event.is_set():
            raise Cancelled(CANCELLED_TEXT)

    def watching(self, progress: Progress) -> Progress:
        """``progress``, checking the token first at every call (so a long loop that reports its
        progress stops at its next step)."""

        def checked(stage: str, fraction: float) -> None:
            self.check()
            progress(stage, fraction)

        return checked
