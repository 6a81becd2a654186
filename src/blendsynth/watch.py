"""`blendsynth watch`: a live loop around a ``Session``.

Solves once, then waits on the sculpt's files (its root layer and every layer
it uses, watched through their folders so editors that save by writing a
temporary file and renaming it are seen too) with watchfiles, a maintained
inotify/FSEvents/ReadDirectoryChanges watcher. When they have been quiet for
the debounce time, the sculpt is re-read and re-solved warm, and the result
replaces the output atomically (``outputs.OutputSet``): a viewer reloading it
sees the previous asset or the new one, never half a file. A sculpt that
cannot be read (saved half-way, wrong topology) gets one line and leaves the
previous output in place; Ctrl-C stops the loop with exit code 0.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Sequence

from .errors import BlendsynthError
from .outputs import Terminated
from .options import JobOptions, SynthOptions

#: Longest time (ms) watchfiles groups changes for before yielding them, however busy the folder.
MAX_GROUPING_MS = 5000


def watch_and_resolve(target: str, training: Sequence[str], output: str, options: SynthOptions, job: JobOptions, *,
                      say: Callable[[str], None], name: str | None = None, time: float | None = None,
                      overlay: str | None = None, debounce_ms: int = 250, stop: threading.Event | None = None,
                      threads: int | None = None) -> int:
    """Run the watch loop until Ctrl-C (or ``stop`` is set); returns the exit code (0)."""
    import watchfiles

    from .session import Session

    if threading.current_thread() is threading.main_thread():
        # Ctrl-C stops the loop even where the shell started us with SIGINT ignored (a `&` job)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    clock = _clock()
    session = Session(target, training, options, job, time=time, name=name, threads=threads)
    session.solve(warm=False)
    session.write(output, overlay=overlay)
    wanted = set(session.watched_files())
    say(f"wrote {output} in {clock():.2f} s ({session.characters.n_characters} characters, "
        f"{session.characters.topology.n_points:,} points, {len(session.inputs.expression_names)} expressions); "
        f"watching {', '.join(sorted(os.path.basename(f) for f in wanted))} (Ctrl-C to stop)")
    stop = stop or threading.Event()

    def only_the_sculpt(change, path: str) -> bool:
        return os.path.realpath(path) in wanted

    try:
        while not stop.is_set():
            folders = sorted({os.path.dirname(f) for f in wanted})
            # one watcher for as long as the folders stay the same: saves made while a
            # re-solve runs are queued by it and handled next, never missed
            for changes in watchfiles.watch(*folders, watch_filter=only_the_sculpt, debounce=MAX_GROUPING_MS,
                                            step=debounce_ms, stop_event=stop, raise_interrupt=True, rust_timeout=500,
                                            yield_on_timeout=False):
                saved = sorted({os.path.basename(p) for _, p in changes})
                t = _clock()
                try:
                    res = session.solve()
                    session.write(output, overlay=overlay)
                except BlendsynthError as e:
                    say(f"error: {e}; {output} is unchanged (the last good result)")
                    continue
                what = "; ".join(res.changes) if res.changes else "no character's weight moved by more than 0.05"
                say(f"{', '.join(saved)} saved: re-solved and wrote {output} in {t():.2f} s "
                    f"(compose {res.timings['compose']:.2f}, neutral {res.timings['neutral']:.2f}): {what}")
                files = set(session.watched_files())  # the sculpt may have gained or lost a sublayer
                if files != wanted:
                    wanted.clear()
                    wanted.update(files)
                    if sorted({os.path.dirname(f) for f in files}) != folders:
                        break  # watch the new folders
            else:
                break  # stopped
    except KeyboardInterrupt:
        pass
    except Terminated:
        say("stopped watching (SIGTERM)")
        return 0
    say("stopped watching")
    return 0


def _clock():
    start = time.perf_counter()
    return lambda: time.perf_counter() - start
