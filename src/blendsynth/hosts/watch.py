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
afresh). Each save gets two results: a quick one at once (a warm solve,
marked as a preview in its provenance) and, when the files are still quiet
after it, the exact one (a cold solve: the bytes ``blendsynth synth`` writes
for that sculpt), so the file left when the artist stops is what the farm
makes. A sculpt that cannot be read (saved half-way, wrong topology, other
units) gets one line and leaves the previous output in place; one that is a
FIFO, a device or a folder (which would block a reader for ever) is never
opened: a one-line warning, and the watch goes on. A training
character whose file changes on disk is read again (the session starts over)
rather than read from a file that changed under it. Ctrl-C stops the loop with
exit code 0.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..errors import BlendsynthError, InputsChanged, file_kind
from ..outputs import Terminated
from ..options import JobOptions, RunFlags, SynthOptions

if TYPE_CHECKING:
    from ..job.session import Session, SolveResult

#: Longest time (ms) watchfiles groups changes for before yielding them, however busy the folder.
MAX_GROUPING_MS = 5000
#: How often (ms) the loop looks at the files even when the watcher says nothing.
POLL_MS = 500
#: watchfiles yields once a step of this many ms passed with no new change (so 1-2 steps after
#: the last one); the rest of the debounce is waited here, from that moment: a save is taken
#: debounce + at most one step after the files went quiet, not up to twice the debounce.
STEP_MS = 20


#: {file: (device, inode, size, mtime), or None where it is gone}: what a save changes.
Signatures = dict[str, "tuple[int, ...] | None"]


def _signatures(files: Iterable[str]) -> Signatures:
    from ..stage.files import file_signature

    return {f: file_signature(f) for f in files}


def _folder_ids(folders: Iterable[str]) -> dict[str, tuple[int, ...] | None]:
    """{folder: (device, inode)}: which folder each path is (its contents may change)."""
    return {f: (sig[:2] if sig else None) for f, sig in _signatures(folders).items()}


def watch_and_resolve(
    target: str,
    training: Sequence[str],
    output: str,
    options: SynthOptions,
    job: JobOptions,
    run: RunFlags = RunFlags(),
    *,
    say: Callable[[str], None],
    name: str | None = None,
    overlay: str | None = None,
    debounce_ms: int = 250,
    stop: threading.Event | None = None,
) -> int:
    """Run the watch loop until Ctrl-C (or ``stop`` is set); returns the exit code (0)."""
    _require_watcher()  # before the first solve writes anything
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C stops the loop even where the shell started us with SIGINT ignored (a `&` job)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    clock = _clock()
    loop = _Loop(lambda: _session(target, training, options, job, run, name), output, overlay, say)
    loop.start()
    say(
        f"wrote {output} in {clock():.2f} s ({loop.current.characters.n_characters} characters, "
        f"{loop.current.characters.topology.n_points:,} points, {len(loop.current.inputs.expression_names)} expressions); "
        f"watching {', '.join(sorted({os.path.basename(f) for f in loop.sculpt_files}))} and the training characters' "
        "files (Ctrl-C to stop)"
    )
    stop = stop or threading.Event()
    try:
        while not stop.is_set():
            for changed in _changes(lambda: loop.files, lambda: loop.seen, stop, debounce_ms):
                if loop.saved(changed):
                    break  # the sculpt gained or lost a layer: watch the new folders
    except KeyboardInterrupt:
        pass
    except Terminated:
        say("stopped watching (SIGTERM)")
        return 0
    say("stopped watching")
    return 0


def _require_watcher() -> None:
    """watchfiles, or one line saying what to install (a broken or trimmed environment)."""
    try:
        import watchfiles  # noqa: F401
    except ImportError:
        raise BlendsynthError(
            "blendsynth watch needs 'watchfiles', which is not installed; install it: pip install 'watchfiles>=0.21'"
        ) from None


def _session(target: str, training: Sequence[str], options: SynthOptions, job: JobOptions, run: RunFlags, name: str | None) -> Session:
    from ..job.session import Session

    return Session(target, training, options, job, run, name=name)


class _Loop:
    """What happens on a save: a quick result at once, the exact one when the files are still."""

    def __init__(self, make: Callable[[], Session], output: str, overlay: str | None, say: Callable[[str], None]):
        self.make, self.output, self.overlay, self.say = make, output, overlay, say
        self.own = [p for p in (output, overlay) if p]  # written here: never a reason to re-solve
        self.session: Session | None = None
        self.files: list[str] = []
        self.sculpt_files: list[str] = []
        self.seen: Signatures = {}

    @property
    def current(self) -> Session:
        """The session of the last good (re)start."""
        if self.session is None:
            raise RuntimeError("the watch loop has no session: start() failed or was not called")
        return self.session

    def start(self) -> bool:
        """(Re)read the training set and write the exact result (the first solve is cold);
        True when the files to watch changed."""
        old, self.session = self.session, None
        if old is not None:
            old.close()  # the files changed: nothing may read the old mappings again
        session = self.make()
        session.solve_exact()
        session.write(self.output, overlay=self.overlay)
        self.session = session
        return self._watch_files()

    def _watch_files(self) -> bool:
        """The files to follow now; True when they changed."""
        sculpt = self.current.watched_files(exclude=self.own)
        files = sculpt + self.current.training_files()
        moved = files != self.files
        self.sculpt_files, self.files = sculpt, files
        if moved:
            self.seen = _signatures(files)
        return moved

    def saved(self, changed: list[str]) -> bool:
        """Re-solve after a save; True when the files to watch changed."""
        t = _clock()
        now = _signatures(self.files)
        out = self.output
        odd = [(f, k) for f in self.sculpt_files if (k := file_kind(f))]
        if odd:  # (its type only: a FIFO or a device is never opened)
            self.seen = now
            f, kind = odd[0]
            self.say(f"warning: {f} is {kind}, not a file; {out} is unchanged until the sculpt is a file again")
            return False
        try:
            stale = self.session.training_changed() if self.session is not None else ["the training set"]
            if stale:
                self.say(f"{', '.join(os.path.basename(p) for p in stale)} changed on disk: reading the training characters again")
                moved = self.start()
                self.say(f"wrote {out} in {t():.2f} s: the exact result (as blendsynth synth writes it)")
                return moved
            res = self.current.solve()
            self.current.write(out, overlay=self.overlay)
        except InputsChanged as e:  # a training file changed while it was read: read them all again
            self.say(f"{e}; reading the training characters again")
            try:
                self.start()
            except BlendsynthError as e2:
                self.say(f"error: {e2}; {out} is unchanged (the last good result)")
            self.seen = now
            return False
        except BlendsynthError as e:
            self.seen = now  # this state of the files is refused: wait for the next save
            self.say(f"error: {e}; {out} is unchanged (the last good result)")
            return False
        self.seen = now
        what = "; ".join(res.changes) if res.changes else "no character's weight moved by more than 0.05"
        self.say(
            f"{', '.join(changed)} saved: quick result written to {out} in {t():.2f} s "
            f"(compose {res.timings['compose']:.2f}, neutral {res.timings['neutral']:.2f}): {what}"
        )
        self._exact(now, t, res)
        return self._watch_files()

    def _exact(self, now: Signatures, t: Callable[[], float], quick: SolveResult) -> None:
        """The exact result over the quick one, unless the sculpt changed meanwhile (then the next save's turn)."""
        if _signatures(self.files) != now:
            return
        try:
            res = self.current.solve_exact(quick.sculpt)
            if _signatures(self.files) != now:
                return
            self.current.write(self.output, overlay=self.overlay)
        except BlendsynthError as e:
            self.say(f"error: {e}; {self.output} holds the quick result")
            return
        same = np.array_equal(res.composition.labels, quick.composition.labels)
        self.say(
            f"exact result written to {self.output} in {t():.2f} s after the save (as blendsynth synth writes it; "
            f"{'the same labels as the quick one' if same else f'labels differ from the quick one on {(res.composition.labels != quick.composition.labels).mean() * 100:.1f}% of vertices'})"
        )


def _changes(
    files: Callable[[], list[str]], seen: Callable[[], Signatures], stop: threading.Event, debounce_ms: int
) -> Iterator[list[str]]:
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
    watcher = watchfiles.watch(
        *present,
        watch_filter=lambda change, path: path in wanted or os.path.realpath(path) in wanted,
        debounce=MAX_GROUPING_MS,
        step=min(STEP_MS, debounce_ms),
        stop_event=stop,
        raise_interrupt=True,
        rust_timeout=POLL_MS,
        yield_on_timeout=True,
    )
    candidate = None  # a change found by looking, not by the watcher: yielded once it holds still
    while True:
        try:
            events = next(watcher)
        except (StopIteration, OSError):  # stopped, or a folder vanished under the watcher ("No path was found")
            return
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
        if events and debounce_ms > STEP_MS:  # quiet for a step already: the rest of the debounce
            if stop.wait((debounce_ms - STEP_MS) / 1000) or _signatures(files()) != now:
                continue  # stopped, or written again meanwhile: its own events come next
        yield differ
        if set(files()) != names:
            return


def _clock() -> Callable[[], float]:
    start = time.perf_counter()
    return lambda: time.perf_counter() - start
