"""One output-safety mechanism for every writer: all or nothing, never over an input.

    with OutputSet(protected=input_paths) as out:
        out.add_file(args.output, "--output")          # checked now, before any work
        out.add_folder(args.preview, "--preview")
        ...work...
        save(stage, out.temp_for(args.output))         # written beside its destination
        write_pictures(out.staging_for(args.preview))
        out.commit()                                   # renamed into place, together

Every destination is checked before any work: not an input or a layer of the
recipe stage (``protected``), not another destination of the same run, not a
folder where a file is meant (nor a file where a folder is), and its folder
creatable and writable. Everything is first written into a private folder
of the run (under the system's temporary folder), never into a destination.
``commit`` then copies each file into an *unnamed* file in its destination's
folder (``O_TMPFILE``: it vanishes by itself if the process is killed, even
by SIGKILL), and only when all are copied gives each a fresh unique name and
renames it over its destination, one file after the other in a few
microseconds, with SIGINT/SIGTERM held off. On any failure before that, or a
signal, the private folder goes and every destination is exactly as it was.
(The one window left: a SIGKILL between two of those final renames.) Where the
filesystem has no unnamed files, the copies get unique exclusive names beside
their destinations instead.

``signals_as_exceptions`` turns SIGTERM (what ``timeout`` and farm schedulers
send) into an exception, so the same clean-up runs as for Ctrl-C.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
import threading

from .errors import OutputError

#: What a stage blendsynth writes may be called (--output, --overlay, --save-recipe, a recipe's output).
STAGE_EXTENSIONS = (".usd", ".usda", ".usdc")
#: The words every refusal of a recipe without an output starts with.
NO_RECIPE_OUTPUT = "the recipe authors no blendsynth:recipe:output"


def not_a_stage_name(path: str) -> bool:
    """True when ``path`` does not end in one of STAGE_EXTENSIONS (say so: "must end in .usdc, .usda or .usd")."""
    return os.path.splitext(path)[1].lower() not in STAGE_EXTENSIONS


class Terminated(BaseException):
    """SIGTERM arrived: unwind (cleaning up) like KeyboardInterrupt does."""


#: Paths committed by the last OutputSet to finish, in this process: a signal held off
#: during a commit arrives just after it, when the new set is already complete.
LAST_COMMITTED: list[str] = []
#: The signals that arrived inside ``signals_as_exceptions``, in this process: one that lands inside
#: a USD call can come back out of it as another error (seen: a TypeError about ArResolverContext);
#: the job was interrupted all the same, and says so.
SIGNALLED: list[int] = []


@contextlib.contextmanager
def signals_as_exceptions():
    """Within the block, SIGTERM raises Terminated (SIGINT already raises KeyboardInterrupt)."""

    def handler(signum, frame):
        SIGNALLED.append(signum)
        raise Terminated(signum)

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _nearest_existing(path: str) -> str:
    probe = os.path.abspath(path)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    return probe


def check_folder(folder: str, what: str) -> None:
    """Refuse a folder that is a file or cannot be written or created (nothing is created)."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise OutputError(f"{folder}: the {what} folder is a file; choose a folder")
    probe = _nearest_existing(folder)
    if not os.path.isdir(probe):
        raise OutputError(f"{folder}: cannot create the {what} folder ({probe} is a file)")
    if not os.access(probe, os.W_OK | os.X_OK) or not _can_create_in(probe):
        raise OutputError(
            f"{folder}: the {what} folder {'is' if probe == os.path.abspath(folder) else 'cannot be created: ' + probe + ' is'} not writable"
        )


def _can_create_in(folder: str) -> bool:
    """Whether a file can really be made in ``folder`` (access() says yes to root everywhere,
    /proc and read-only mounts included): an unnamed file, else a named one removed at once."""
    try:
        os.close(os.open(folder, os.O_TMPFILE | os.O_WRONLY, 0o600))
        return True
    except (OSError, AttributeError):
        pass
    try:
        fd, name = tempfile.mkstemp(prefix=".blendsynth-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True


def _unique_name(dest: str) -> str:
    """A name beside ``dest`` that nothing has (never followed: it does not exist)."""
    folder, base = os.path.split(os.path.abspath(dest))
    while True:
        name = os.path.join(folder, f".{base}.{os.urandom(6).hex()}.blendsynth")
        if not os.path.lexists(name):
            return name


def _copy_beside(src: str, folder: str, base: str, mode: int) -> tuple[int, str | None]:
    """Copy ``src`` into a new file in ``folder``: unnamed (O_TMPFILE) where the filesystem
    allows, else exclusively created under a unique name. Returns (fd, name or None)."""
    named = None
    try:
        fd = os.open(folder, os.O_TMPFILE | os.O_WRONLY, mode)
    except (OSError, AttributeError):
        named = _unique_name(os.path.join(folder, base))
        fd = os.open(named, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), mode)
    try:
        with open(src, "rb") as f:
            while chunk := f.read(1 << 20):
                view = memoryview(chunk)
                while view:
                    view = view[os.write(fd, view) :]
        os.fsync(fd)
        os.fchmod(fd, mode)
    except BaseException:
        os.close(fd)
        if named:
            os.unlink(named)
        raise
    return fd, named


def _link_unnamed(fd: int, name: str) -> None:
    """Give an O_TMPFILE file a name: linkat(/proc/self/fd/N, AT_SYMLINK_FOLLOW), no privileges needed.
    (os.link follows the /proc link only when given a directory fd.)"""
    proc = os.open("/proc", os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.link(f"self/fd/{fd}", name, src_dir_fd=proc, follow_symlinks=True)
    finally:
        os.close(proc)


def ensure_folder(folder: str, what: str) -> str:
    """``check_folder``, then make it (and its parents)."""
    check_folder(folder, what)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{folder}: cannot create the {what} folder ({e.strerror})") from None
    return folder


#: Private folders of runs are ``<tmp>/blendsynth-run-<pid>-<random>``; a run killed by
#: SIGKILL cannot remove its own, so the next run removes those whose process is gone.
RUN_PREFIX = "blendsynth-run-"


def remove_abandoned_runs(tmp: str | None = None) -> list[str]:
    """Remove the private folders of runs whose process no longer exists; returns them."""
    tmp = tmp or tempfile.gettempdir()
    removed = []
    try:
        names = os.listdir(tmp)
    except OSError:
        return removed
    for name in names:
        if not name.startswith(RUN_PREFIX):
            continue
        pid = name[len(RUN_PREFIX) :].split("-", 1)[0]
        path = os.path.join(tmp, name)
        if not pid.isdigit() or int(pid) == os.getpid() or not os.path.isdir(path) or os.path.islink(path):
            continue
        try:
            os.kill(int(pid), 0)
            continue  # alive (or not ours to signal): leave it
        except ProcessLookupError:
            pass
        except PermissionError:
            continue
        if os.stat(path).st_uid == os.getuid():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


class OutputSet:
    """The files and folders one run writes (see the module docstring)."""

    def __init__(self, protected=frozenset()):
        self.protected = {os.path.realpath(p) for p in protected}
        self._files: dict[str, str] = {}  # real destination -> what (flag)
        self._folders: dict[str, str] = {}
        self._temps: dict[str, str] = {}  # destination -> temporary file
        self._staging: dict[str, str] = {}  # destination folder -> staging folder
        self._private_dir: str | None = None
        self.committed: list[str] = []

    # -- declaring -------------------------------------------------------------------
    def _claim(self, path: str, what: str) -> str:
        real = os.path.realpath(path)
        if real in self.protected:
            raise OutputError(f"{path}: the {what} file would overwrite an input stage; choose another {what}")
        for table in (self._files, self._folders):
            if real in table:
                raise OutputError(f"{path}: {table[real]} and {what} name the same file; give each its own")
        return real

    def add_file(self, path: str, what: str) -> str:
        real = self._claim(path, what)
        if os.path.isdir(path):
            raise OutputError(f"{path}: the {what} is a folder; name a file")
        if os.path.islink(path) and not os.path.exists(path):
            raise OutputError(f"{path}: the {what} is a dangling link; remove it or choose another {what}")
        check_folder(os.path.dirname(os.path.abspath(path)), f"{what} file's")
        self._files[real] = what
        return path

    def add_folder(self, folder: str, what: str) -> str:
        real = self._claim(folder, what)
        check_folder(folder, what)
        self._folders[real] = what
        return folder

    def destinations(self) -> list[str]:
        """Every file and folder declared (real paths, sorted)."""
        return sorted({*self._files, *self._folders})

    # -- writing -----------------------------------------------------------------------
    def _private(self) -> str:
        if self._private_dir is None:
            remove_abandoned_runs()
            self._private_dir = tempfile.mkdtemp(prefix=f"{RUN_PREFIX}{os.getpid()}-")
        return self._private_dir

    def temp_for(self, path: str) -> str:
        """Where to write ``path`` for now (in the run's private folder; same file extension)."""
        if os.path.realpath(path) not in self._files:
            raise OutputError(f"{path}: not a declared output of this run")
        if path not in self._temps:
            self._temps[path] = os.path.join(self._private(), f"{len(self._temps)}-{os.path.basename(path)}")
        return self._temps[path]

    def staging_for(self, folder: str) -> str:
        """A private folder whose files will be moved into ``folder`` on commit."""
        if os.path.realpath(folder) not in self._folders:
            raise OutputError(f"{folder}: not a declared output folder of this run")
        if folder not in self._staging:
            self._staging[folder] = tempfile.mkdtemp(prefix="pictures-", dir=self._private())
        return self._staging[folder]

    # -- ending ------------------------------------------------------------------------
    def _pairs(self) -> list[tuple[str, str]]:
        pairs = [(tmp, path) for path, tmp in self._temps.items() if os.path.exists(tmp)]
        for folder, staging in self._staging.items():
            pairs += [(os.path.join(staging, name), os.path.join(folder, name)) for name in sorted(os.listdir(staging))]
        return pairs

    def commit(self) -> list[str]:
        """Copy everything beside its destination unnamed, then name and rename each into place."""
        umask = os.umask(0)
        os.umask(umask)
        prepared = []
        try:
            for src, dest in self._pairs():
                folder = os.path.dirname(os.path.abspath(dest))
                os.makedirs(folder, exist_ok=True)
                prepared.append((_copy_beside(src, folder, os.path.basename(dest), 0o666 & ~umask), dest))
            mask = {signal.SIGINT, signal.SIGTERM}
            old = signal.pthread_sigmask(signal.SIG_BLOCK, mask)
            try:
                self._rename_all(prepared)
                LAST_COMMITTED[:] = self.committed
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
        except OSError as e:
            raise OutputError(
                f"{getattr(e, 'filename', None) or 'an output'}: cannot be written ({e.strerror or e}); previous outputs kept"
            ) from None
        finally:
            for (fd, named), _ in prepared:
                os.close(fd)
                if named is not None and os.path.lexists(named):
                    os.unlink(named)
        self.abort()
        return list(self.committed)

    def _rename_all(self, prepared) -> None:
        """Name and rename every prepared file into place, as one set. The renames run on a thread
        of their own: Python runs signal handlers on the main thread only, and a signal it took
        just before the mask (pending, not yet raised) would otherwise interrupt the set half way;
        here the main thread waits for the whole set, then raises what interrupted it."""
        errors: list[BaseException] = []

        def rename() -> None:
            try:
                for (fd, named), dest in prepared:
                    if named is None:  # unnamed: give it a unique name, then the destination's
                        named = _unique_name(dest)
                        _link_unnamed(fd, named)
                    os.replace(named, dest)
                    self.committed.append(dest)
            except BaseException as e:  # handed to the main thread
                errors.append(e)

        worker = threading.Thread(target=rename, name="blendsynth-commit")
        worker.start()
        pending = None
        while worker.is_alive():
            try:
                worker.join()
            except (KeyboardInterrupt, Terminated) as e:  # the set first; the interruption after it
                pending = pending or e
        if errors:
            raise errors[0]
        if pending is not None:
            LAST_COMMITTED[:] = self.committed
            raise pending

    def abort(self) -> None:
        """Remove the run's private folder; destinations are never touched."""
        if self._private_dir is not None:
            shutil.rmtree(self._private_dir, ignore_errors=True)
            self._private_dir = None
        self._temps.clear()
        self._staging.clear()

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.abort()  # after a commit there is nothing left to remove
