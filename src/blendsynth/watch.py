"""`blendsynth watch`: a live loop around a ``Session``.

Solves once, then follows the sculpt's files: its root layer (as named, so a
link pointed elsewhere is followed too) and every layer it uses, watched
through their folders with watchfiles (a maintained inotify/FSEvents/
ReadDirectoryChanges watcher), so editors that save by writing a temporary
file and renaming it are seen. What decides a re-solve is the files
themselves: each one's identity, size and modification time, compared with
what the last solve read; the watcher only says when to look, and every half
second the loop looks anyway (a folder removed and made again, or a link
retargeted, leaves an inotify watch blind; the folders are then watched
afresh). A sculpt that cannot be read (saved half-way, wrong topology, other
units) gets one line and leaves the previous output in place. A training
character whose file changes on disk is read again (the session starts over)
rather than read from a file that changed under it. Ctrl-C stops the loop with
exit code 0.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Sequence

from .errors import BlendsynthError, InputsChanged
from .outputs import Terminated
from .options import JobOptions, SynthOptions

#: Longest time (ms) watchfiles groups changes for before yielding them, however busy the folder.
MAX_GROUPING_MS = 5000
#: How often (ms) the loop looks at the files even when the watcher says nothing.
POLL_MS = 500


def _signatures(files) -> dict:
    from .stage.read import file_signature

    return {f: file_signature(f) for f in files}


def _folder_ids(folders) -> dict:
    """{folder: (device, inode)}: which folder each path is (its contents may change)."""
    return {f: (sig[:2] if sig else None) for f, sig in _signatures(folders).items()}


def watch_and_resolve(target: str, training: Sequence[str], output: str, options: SynthOptions, job: JobOptions, *,
                      say: Callable[[str], None], name: str | None = None, time: float | None = None,
                      overlay: str | None = None, debounce_ms: int = 250, stop: threading.Event | None = None,
                      threads: int | None = None) -> int:
    """Run the watch loop until Ctrl-C (or ``stop`` is set); returns the exit code (0)."""
    from .session import Session

    if threading.current_thread() is threading.main_thread():
        # Ctrl-C stops the loop even where the shell started us with SIGINT ignored (a `&` job)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    clock = _clock()
    own = [p for p in (output, overlay) if p]  # written here: never a reason to re-solve

    def start(old: Session | None = None) -> Session:
        if old is not None:
            old.close()  # the files changed: nothing may read the old mappings again
        s = Session(target, training, options, job, time=time, name=name, threads=threads)
        s.solve(warm=False)
        s.write(output, overlay=overlay)
        return s

    session = start()
    sculpt_files = session.watched_files(exclude=own)
    files = sculpt_files + session.training_files()
    seen = _signatures(files)
    say(f"wrote {output} in {clock():.2f} s ({session.characters.n_characters} characters, "
        f"{session.characters.topology.n_points:,} points, {len(session.inputs.expression_names)} expressions); "
        f"watching {', '.join(sorted({os.path.basename(f) for f in sculpt_files}))} and the training characters' "
        "files (Ctrl-C to stop)")
    stop = stop or threading.Event()
    try:
        while not stop.is_set():
            for changed in _changes(lambda: files, lambda: seen, stop, debounce_ms):
                t = _clock()
                now = _signatures(files)
                try:
                    changed_training = session.training_changed() if session is not None else ["the training set"]
                    if changed_training:
                        say(f"{', '.join(os.path.basename(p) for p in changed_training)} changed on disk: "
                            "reading the training characters again")
                        old, session = session, None
                        session = start(old)
                        res = session.result
                    else:
                        res = session.solve()
                        session.write(output, overlay=overlay)
                except InputsChanged as e:  # a training file changed while it was read: read them all again
                    say(f"{e}; reading the training characters again")
                    old, session = session, None
                    try:
                        session = start(old)
                    except BlendsynthError as e2:
                        say(f"error: {e2}; {output} is unchanged (the last good result)")
                    seen = now
                    continue
                except BlendsynthError as e:
                    seen = now  # this state of the files is refused: wait for the next save
                    say(f"error: {e}; {output} is unchanged (the last good result)")
                    continue
                seen = now
                what = "; ".join(res.changes) if res.changes else "no character's weight moved by more than 0.05"
                say(f"{', '.join(changed)} saved: re-solved and wrote {output} in {t():.2f} s "
                    f"(compose {res.timings['compose']:.2f}, neutral {res.timings['neutral']:.2f}): {what}")
                new_files = session.watched_files(exclude=own) + session.training_files()  # a sublayer may come or go
                if new_files != files:
                    files = new_files
                    seen = _signatures(files)
                    break  # watch the new folders
    except KeyboardInterrupt:
        pass
    except Terminated:
        say("stopped watching (SIGTERM)")
        return 0
    say("stopped watching")
    return 0


def _changes(files: Callable[[], list], seen: Callable[[], dict], stop: threading.Event, debounce_ms: int):
    """Yield the names of the sculpt's files that differ from ``seen()`` once they are quiet;
    returns (to be called again) when the folders must be watched afresh."""
    import watchfiles

    folders = sorted({os.path.dirname(f) for f in files()})
    present = [f for f in folders if os.path.isdir(f)]
    if not present:  # every folder is gone for now: look again shortly
        stop.wait(POLL_MS / 1000)
        return
    identity = _folder_ids(folders)
    names = set(files())
    wanted = names | {os.path.realpath(f) for f in names}
    candidate = None  # a change found by looking, not by the watcher: yielded once it holds still
    for events in watchfiles.watch(*present, watch_filter=lambda change, path: path in wanted or os.path.realpath(path) in wanted,
                                   debounce=MAX_GROUPING_MS, step=debounce_ms, stop_event=stop, raise_interrupt=True,
                                   rust_timeout=POLL_MS, yield_on_timeout=True):
        if _folder_ids(folders) != identity:
            return  # a folder was removed, made again or moved: watch afresh
        now = _signatures(files())
        differ = sorted({os.path.basename(f) for f in now if now[f] != seen().get(f)})
        if not differ:
            candidate = None
            continue
        if not events and now != candidate:  # seen by looking: wait one more look for it to settle
            candidate = now
            continue
        candidate = None
        yield differ
        if set(files()) != names:
            return


def _clock():
    start = time.perf_counter()
    return lambda: time.perf_counter() - start
