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
creatable and writable. Temporary files are created exclusively, with unique
names, in the destination's own folder (so the final rename is atomic and a
pre-planted link is never followed); pictures go to a unique staging folder.
Nothing reaches a destination until ``commit``, which renames everything in
one go with SIGINT/SIGTERM held off; on any failure before that, or a signal,
every temporary file goes and every destination is exactly as it was.

``signals_as_exceptions`` turns SIGTERM (what ``timeout`` and farm schedulers
send) into an exception, so the same clean-up runs as for Ctrl-C.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile

from .errors import OutputError


class Terminated(BaseException):
    """SIGTERM arrived: unwind (cleaning up) like KeyboardInterrupt does."""


@contextlib.contextmanager
def signals_as_exceptions():
    """Within the block, SIGTERM raises Terminated (SIGINT already raises KeyboardInterrupt)."""
    def handler(signum, frame):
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


def _check_creatable(folder: str, what: str) -> None:
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise OutputError(f"{folder}: the {what} folder is a file; choose a folder")
    probe = _nearest_existing(folder)
    if not os.path.isdir(probe):
        raise OutputError(f"{folder}: cannot create the {what} folder ({probe} is a file)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{folder}: the {what} folder {'is' if probe == os.path.abspath(folder) else 'cannot be created: ' + probe + ' is'} not writable")


class OutputSet:
    """The files and folders one run writes (see the module docstring)."""

    def __init__(self, protected=frozenset()):
        self.protected = {os.path.realpath(p) for p in protected}
        self._files: dict[str, str] = {}  # real destination -> what (flag)
        self._folders: dict[str, str] = {}
        self._temps: dict[str, str] = {}  # destination -> temporary file
        self._staging: dict[str, str] = {}  # destination folder -> staging folder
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
        _check_creatable(os.path.dirname(os.path.abspath(path)), f"{what} file's")
        self._files[real] = what
        return path

    def add_folder(self, folder: str, what: str) -> str:
        real = self._claim(folder, what)
        _check_creatable(folder, what)
        self._folders[real] = what
        return folder

    # -- writing -----------------------------------------------------------------------
    def temp_for(self, path: str) -> str:
        """A fresh, exclusively created, uniquely named file beside ``path`` to write it into."""
        real = os.path.realpath(path)
        if real not in self._files:
            raise OutputError(f"{path}: not a declared output of this run")
        if path in self._temps:
            return self._temps[path]
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp" + os.path.splitext(path)[1], dir=folder)
        os.close(fd)
        self._temps[path] = tmp
        return tmp

    def staging_for(self, folder: str) -> str:
        """A fresh staging folder whose files will be moved into ``folder`` on commit."""
        if os.path.realpath(folder) not in self._folders:
            raise OutputError(f"{folder}: not a declared output folder of this run")
        if folder not in self._staging:
            self._staging[folder] = tempfile.mkdtemp(prefix=".blendsynth-staging-", dir=_nearest_existing(folder))
        return self._staging[folder]

    # -- ending ------------------------------------------------------------------------
    def commit(self) -> list[str]:
        """Move everything written into place (signals held off until done); returns the paths."""
        mask = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, mask)
        try:
            umask = os.umask(0)
            os.umask(umask)
            for path, tmp in self._temps.items():
                os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a published asset follows the umask
                os.replace(tmp, path)
                self.committed.append(path)
            self._temps.clear()
            for folder, staging in self._staging.items():
                os.makedirs(folder, exist_ok=True)
                for name in sorted(os.listdir(staging)):
                    os.replace(os.path.join(staging, name), os.path.join(folder, name))
                    self.committed.append(os.path.join(folder, name))
                os.rmdir(staging)
            self._staging.clear()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        return list(self.committed)

    def abort(self) -> None:
        """Remove every temporary file and staging folder; destinations are never touched."""
        for tmp in self._temps.values():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        self._temps.clear()
        for staging in self._staging.values():
            shutil.rmtree(staging, ignore_errors=True)
        self._staging.clear()

    def __enter__(self) -> "OutputSet":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.abort()  # after a commit there is nothing left to remove
