"""One output-safety mechanism for every writer: all or nothing, never over an input.

    with OutputSet(protected=input_paths) as out:
        out.add_file(args.output, "--output")          # checked now, before any work
        out.add_folder(args.preview, "--preview")
        ...work...
        save(stage, out.temp_for(args.output))         # written beside its destination
        write_pictures(out.staging_for(args.preview))
        out.commit()                                   # renamed into place, together

Every destination is checked before any work: not an input of the job
(``protected``: {real path: what it is}, every file the job's plan reads: the
stages and all their layers, texture files and their UDIM tiles, masks, lock
files), not a file the command itself writes as it runs (``COMMAND_FILES``: its
--log-file, convert's and batch's --report), not another destination of the
same run, not a folder where a file is meant (nor a file where a folder is),
and its folder creatable and writable. An *owned* folder (a result's
``NEW_textures/``: ``add_folder(..., owned=True)``) is never a link, holds no
input and no other destination, and on commit loses the files an earlier run
wrote there that this one does not write (``MANIFEST`` lists them, with their
hashes: a file someone changed or put there is never removed). Everything is first written into a private folder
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
import hashlib
import json
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from types import FrameType, TracebackType
from typing import TypeVar

from .errors import OutputError

T = TypeVar("T")

#: What a stage blendsynth writes may be called (--output, --overlay, --save-recipe, a recipe's output).
STAGE_EXTENSIONS = (".usd", ".usda", ".usdc")
#: The words every refusal of a recipe without an output starts with.
NO_RECIPE_OUTPUT = "the recipe authors no blendsynth:recipe:output"


def texture_folder(output: str) -> str:
    """Where a result's composed textures go: ``NEW_textures/`` beside ``NEW.usdc`` (so out/A.usdc and
    out/A.usda would share one: ``shared_texture_folder`` refuses that)."""
    return os.path.splitext(output)[0] + "_textures"


def shared_texture_folder(output: str) -> str:
    """The real path of ``output``'s textures folder (a key for ``stage.recipe.shared_outputs``)."""
    return os.path.realpath(texture_folder(output))


def outputs_in_texture_folders(items: Iterable[tuple[T, str | None]]) -> list[tuple[T, str, T, str]]:
    """(item, its output, owner, the owner's textures folder) for each of ``items`` ((item, output path)
    pairs: recipes, tasks) whose output lies inside another's textures folder, an owned folder (its
    file would be lost to, or mistaken for, that writer's maps): refused as synth refuses an --overlay there."""
    outputs = [(item, out) for item, out in items if out]
    found = []
    for item, out in outputs:
        real = os.path.realpath(out)
        for owner, owner_out in outputs:
            if owner is not item and _inside(real, shared_texture_folder(owner_out)):
                found.append((item, out, owner, texture_folder(owner_out)))
                break
    return found


def in_texture_folder_text(recipe: str, output: str, owner: str, folder: str) -> str:
    """The refusal of a recipe whose output lies in another recipe's textures folder (convert's, batch's)."""
    return f"{output}: the output of {recipe} is inside {folder}, the textures folder recipe {owner} writes; choose another output"


def not_a_stage_name(path: str) -> bool:
    """True when ``path`` does not end in one of STAGE_EXTENSIONS (say so: "must end in .usdc, .usda or .usd")."""
    return os.path.splitext(path)[1].lower() not in STAGE_EXTENSIONS


#: What an input is called in a refusal when its plan did not say.
AN_INPUT = "an input stage"
#: The file in an owned folder listing what blendsynth wrote there: {"files": {name: sha256}}.
MANIFEST = ".blendsynth-files.json"

#: Files the running command writes outside any job's OutputSet: {real path: (path as given, what)}
#: (``command_files``). No job may read one or write over one, nor put a file over it.
COMMAND_FILES: dict[str, tuple[str, str]] = {}


#: Command files that could not be written ({real path: the error}, ``command_file_failed``): while one
#: of COMMAND_FILES is among them, no OutputSet commits (the job's log would be incomplete).
FAILED_COMMAND_FILES: dict[str, OSError] = {}


def command_file_failed(path: str, error: OSError) -> None:
    """``path`` (a --log-file) could not be written: every later commit refuses, naming it."""
    FAILED_COMMAND_FILES.setdefault(os.path.realpath(path), error)


def _refuse_failed_command_files() -> None:
    for real, (given, flag) in COMMAND_FILES.items():
        error = FAILED_COMMAND_FILES.get(real)
        if error is not None:
            raise OutputError(
                f"{given}: the {flag} file cannot be written ({error.strerror or error}); nothing written, previous outputs kept"
            )


@contextlib.contextmanager
def command_files(files: Mapping[str, str]) -> Iterator[None]:
    """Within the block, every OutputSet refuses a job that reads or writes one of ``files``
    ({path: what, e.g. "--log-file"}): they are appended to or written by the command itself."""
    added = {os.path.realpath(p): (p, what) for p, what in files.items() if p}
    saved = dict(COMMAND_FILES)
    COMMAND_FILES.update(added)
    try:
        yield
    finally:
        COMMAND_FILES.clear()
        COMMAND_FILES.update(saved)


def _as_table(protected: Collection[str]) -> dict[str, str]:
    """{real path: what it is} of ``protected`` (a mapping of that, or paths: each AN_INPUT)."""
    items = protected.items() if isinstance(protected, Mapping) else ((p, AN_INPUT) for p in protected)
    return {os.path.realpath(p): what for p, what in items}


def file_id(path: str) -> tuple[int, int] | None:
    """(st_dev, st_ino) of the file at ``path`` (links followed), or None when there is none: two names
    of one file (a hard link) have the same, where their real paths differ."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return (st.st_dev, st.st_ino)


def same_file_in(path: str, table: Collection[str]) -> str | None:
    """The key of ``table`` (real paths) that is the file at ``path``: by real path, else by
    (st_dev, st_ino), so that a hard link to one of them is found too; None when none is."""
    real = os.path.realpath(path)
    if real in table:
        return real
    ident = file_id(real)
    if ident is None:
        return None
    return next((key for key in table if file_id(key) == ident), None)


def _inside(real: str, folder_real: str) -> bool:
    return real.startswith(folder_real.rstrip(os.sep) + os.sep)


def _named(path: str, real: str) -> str:
    """``path``, and where it really is when a link leads elsewhere."""
    return path if os.path.abspath(path) == real else f"{path} (really {real})"


def file_stems(rel_paths: Sequence[str]) -> list[str]:
    """The file-name stem of each mesh's files (texture maps, bakes), one to one: its path with "/" as "_" ("Head/Skin" ->
    "Head_Skin"), and where two paths would share that ("Head/Skin" and "Head_Skin"), each of them
    followed by a hash of its own path ("Head_Skin-3f2a9c"), stable from run to run."""
    plain = [rel.strip("/").replace("/", "_") or "mesh" for rel in rel_paths]
    width = 6
    while True:
        stems = [f"{p}-{hashlib.sha1(rel.encode()).hexdigest()[:width]}" if plain.count(p) > 1 else p for p, rel in zip(plain, rel_paths)]
        if len(set(stems)) == len(stems) or width >= 40:
            return stems
        width += 4


#: The files a --preview folder may get (``images.preview.write_previews``; which of them depends on the result).
PREVIEW_FILES = ("contact_sheet.png", "composition.png", "expressions.png", "residual.png")
#: What each mesh's bake files are called after its stem (``images.maps.write_maps``).
BAKE_SUFFIXES = ("maps.exr", "dominant.png", "residual.png")


def bake_files(rel_paths: Sequence[str]) -> list[str]:
    """The names of the files a bake of meshes ``rel_paths`` writes (known before any work)."""
    return [f"{stem}_{suffix}" for stem in file_stems(rel_paths) for suffix in BAKE_SUFFIXES]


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
def signals_as_exceptions() -> Iterator[None]:
    """Within the block, SIGTERM raises Terminated (SIGINT already raises KeyboardInterrupt)."""

    def handler(signum: int, frame: FrameType | None) -> None:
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


def _copy_beside(src: str, folder: str, base: str, mode: int, digest: hashlib._Hash | None = None) -> tuple[int, str | None]:
    """Copy ``src`` into a new file in ``folder``: unnamed (O_TMPFILE) where the filesystem
    allows, else exclusively created under a unique name. Returns (fd, name or None); ``digest``
    (a hashlib object) is fed the bytes copied."""
    named = None
    try:
        fd = os.open(folder, os.O_TMPFILE | os.O_WRONLY, mode)
    except (OSError, AttributeError):
        named = _unique_name(os.path.join(folder, base))
        fd = os.open(named, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), mode)
    try:
        with open(src, "rb") as f:
            while chunk := f.read(1 << 20):
                if digest is not None:
                    digest.update(chunk)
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


def _sha256(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def _link_unnamed(fd: int, name: str) -> None:
    """Give an O_TMPFILE file a name: linkat(/proc/self/fd/N, AT_SYMLINK_FOLLOW), no privileges needed.
    (os.link follows the /proc link only when given a directory fd.)"""
    proc = os.open("/proc", os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.link(f"self/fd/{fd}", name, src_dir_fd=proc, follow_symlinks=True)
    finally:
        os.close(proc)


def _make_folders(folder: str, created: list[str]) -> None:
    """``os.makedirs``, each folder it makes appended to ``created`` (outermost first)."""
    missing = []
    path = os.path.abspath(folder)
    while not os.path.isdir(path):
        missing.append(path)
        path = os.path.dirname(path)
    for path in reversed(missing):
        with contextlib.suppress(FileExistsError):
            os.mkdir(path)
            created.append(path)


def _remove_made(created: list[str]) -> None:
    """The folders ``_make_folders`` made, innermost first, each only if it is still empty."""
    for path in reversed(created):
        with contextlib.suppress(OSError):
            os.rmdir(path)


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
    removed: list[str] = []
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


def _stale_files(folder: str, written: Mapping[str, str]) -> list[str]:
    """The files of an earlier run in the owned ``folder`` that this run does not write: listed in its
    MANIFEST, plain files (never links), their content still what blendsynth wrote (a file a person
    changed or put there stays)."""
    listing = os.path.join(folder, MANIFEST)
    try:
        if os.path.islink(listing) or not os.path.isfile(listing):
            return []
        with open(listing) as f:
            before = json.load(f).get("files", {})
    except (OSError, ValueError, AttributeError):
        return []
    stale = []
    for name, digest in sorted(before.items() if isinstance(before, dict) else ()):
        if name in written or not isinstance(name, str) or os.path.basename(name) != name or name in ("", ".", "..", MANIFEST):
            continue
        path = os.path.join(folder, name)
        if os.path.islink(path) or not os.path.isfile(path) or _sha256(path) != digest:
            continue
        stale.append(path)
    return stale


class OutputSet:
    """The files and folders one run writes (see the module docstring)."""

    def __init__(self, protected: Collection[str] = frozenset()) -> None:
        self.protected = _as_table(protected)
        self._files: dict[str, str] = {}  # real destination -> what (flag)
        self._folders: dict[str, str] = {}
        self._owned: dict[str, str] = {}  # real owned folder -> the folder as declared
        self._kept_out: dict[str, tuple[str, str]] = {}  # real folder -> (folder, whose it is)
        self._temps: dict[str, str] = {}  # destination -> temporary file
        self._staging: dict[str, str] = {}  # destination folder -> staging folder
        self._private_dir: str | None = None
        self.committed: list[str] = []
        # A command file is appended to in place (the log), so a hard link to an input is one too: compared
        # by (st_dev, st_ino) as well. The outputs need no such check: each is renamed over its name,
        # which replaces that name's link and never writes into the file an input's other name keeps.
        for real, (given, flag) in COMMAND_FILES.items():
            same = same_file_in(real, self.protected)
            if same is not None:
                shown = _named(given, real) + ("" if same == real else f" (the same file as {same})")
                raise OutputError(f"{shown}: the {flag} file is {self.protected[same]} of this job; name another {flag}")

    # -- declaring -------------------------------------------------------------------
    def _claim(self, path: str, what: str) -> str:
        real = os.path.realpath(path)
        if real in self.protected:
            raise OutputError(f"{_named(path, real)}: the {what} file would overwrite {self.protected[real]}; choose another {what}")
        if real in COMMAND_FILES:
            raise OutputError(f"{path}: {COMMAND_FILES[real][1]} and {what} name the same file; give each its own")
        for table in (self._files, self._folders):
            if real in table:
                raise OutputError(f"{path}: {table[real]} and {what} name the same file; give each its own")
        for folder_real, (folder, owner) in self._kept_out.items():
            if _inside(real, folder_real):
                raise OutputError(f"{path}: the {what} file is inside {folder}, {owner}; choose another {what}")
        return real

    def keep_out(self, folder: str, owner: str) -> None:
        """No destination of this set may lie inside ``folder`` (``owner`` says whose it is: "the
        textures folder of out/A.usdc"): a file there would be lost to, or mistaken for, that writer's."""
        self._kept_out[os.path.realpath(folder)] = (folder, owner)

    def add_file(self, path: str, what: str) -> str:
        real = self._claim(path, what)
        if os.path.isdir(path):
            raise OutputError(f"{path}: the {what} is a folder; name a file")
        if os.path.islink(path) and not os.path.exists(path):
            raise OutputError(f"{path}: the {what} is a dangling link; remove it or choose another {what}")
        check_folder(os.path.dirname(os.path.abspath(path)), f"{what} file's")
        self._files[real] = what
        return path

    def add_folder(self, folder: str, what: str, owned: bool = False) -> str:
        """Declare a folder the run writes files into. ``owned``: a folder that is blendsynth's own
        (a result's textures): never a link, no input or other output inside it, and the files an
        earlier run wrote there and this one does not are removed on commit (see ``MANIFEST``)."""
        real = self._claim(folder, what)
        if owned:
            self._check_owned(folder, real, what)
        check_folder(folder, what)
        self._folders[real] = what
        if owned:
            self._owned[real] = folder
            self.keep_out(folder, f"the {what} folder this job owns")
        return folder

    def expect_files(self, folder: str, names: Iterable[str], what: str) -> None:
        """The files a declared folder will get, when their names are known before any work (a bake's,
        a preview's): each refused now, as ``commit`` would refuse it after the work, when it is an input,
        a command file or another destination of this set."""
        for name in names:
            path = os.path.join(folder, name)
            real = os.path.realpath(path)
            if real in self.protected:
                raise OutputError(
                    f"{_named(path, real)}: the {what} file {name} would overwrite {self.protected[real]}; choose another {what} folder"
                )
            if real in COMMAND_FILES:
                raise OutputError(f"{path}: the {what} file {name} would overwrite the {COMMAND_FILES[real][1]} file; give each its own")
            if real in self._files:
                raise OutputError(f"{path}: the {what} file {name} and the {self._files[real]} file are the same file; give each its own")

    def _check_owned(self, folder: str, real: str, what: str) -> None:
        if os.path.islink(folder):
            raise OutputError(
                f"{folder}: the {what} folder is a link (to {os.readlink(folder)}); blendsynth never writes through one: "
                "remove the link or choose another output"
            )
        for inner in sorted(self.protected):
            if _inside(inner, real):
                raise OutputError(f"{folder}: the {what} folder holds {inner}, {self.protected[inner]}; choose another output")
        for inner in sorted(self._files):
            if _inside(inner, real):
                flag = self._files[inner]
                raise OutputError(f"{folder}: the {what} folder holds {inner}, the {flag} file; choose another {flag}")
        for inner, (given, flag) in sorted(COMMAND_FILES.items()):
            if _inside(inner, real):
                raise OutputError(f"{folder}: the {what} folder holds {given}, the {flag} file; choose another {flag}")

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
        """Copy everything beside its destination unnamed, then name and rename each into place;
        then remove the stale files of owned folders (``MANIFEST``)."""
        _refuse_failed_command_files()  # the job's --log-file stopped being written: its record is incomplete
        umask = os.umask(0)
        os.umask(umask)
        prepared = []
        made: list[str] = []  # folders this commit creates: removed again, if still empty, on a failure
        dest = None
        done = False
        try:
            pairs = self._pairs()
            self._check_landing(pairs)
            hashes: dict[str, dict[str, str]] = {real: {} for real in self._owned}
            for src, dest in pairs:
                folder = os.path.dirname(os.path.abspath(dest))
                _make_folders(folder, made)
                owner = hashes.get(os.path.realpath(folder))
                digest = hashlib.sha256() if owner is not None else None
                prepared.append((_copy_beside(src, folder, os.path.basename(dest), 0o666 & ~umask, digest), dest))
                if owner is not None and digest is not None:
                    owner[os.path.basename(dest)] = digest.hexdigest()
            stale = []
            for real, folder in self._owned.items():
                stale += _stale_files(folder, hashes[real])
                dest = os.path.join(folder, MANIFEST)
                listing = os.path.join(self._private(), f"manifest-{len(prepared)}.json")
                with open(listing, "w") as f:
                    json.dump({"written_by": "blendsynth", "files": hashes[real]}, f, indent=1, sort_keys=True)
                _make_folders(folder, made)
                prepared.append((_copy_beside(listing, folder, MANIFEST, 0o666 & ~umask), dest))
            dest = None
            mask = {signal.SIGINT, signal.SIGTERM}
            old = signal.pthread_sigmask(signal.SIG_BLOCK, mask)
            try:
                self._rename_all(prepared)
                LAST_COMMITTED[:] = self.committed
                for path in stale:  # after the new set is in place: the old one stays whole until then
                    with contextlib.suppress(OSError):
                        os.unlink(path)
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
            done = True
        except OSError as e:
            named = dest or getattr(e, "filename2", None) or getattr(e, "filename", None) or "an output"
            raise OutputError(f"{self.shown(named)}: cannot be written ({e.strerror or e}); previous outputs kept") from None
        finally:
            for (fd, named), _ in prepared:
                os.close(fd)
                if named is not None and os.path.lexists(named):
                    os.unlink(named)
            if not done:
                _remove_made(made)
        self.abort()
        return list(self.committed)

    def _check_landing(self, pairs: Sequence[tuple[str, str]]) -> None:
        """Every file about to land, checked again as its destination was: a file named only as it
        was written (a preview, a bake) may not be an input or land inside an owned folder it does
        not belong to."""
        for _, dest in pairs:
            real = os.path.realpath(dest)
            if real in self.protected:
                raise OutputError(f"{_named(dest, real)}: this output would overwrite {self.protected[real]}; nothing written")
            if real in COMMAND_FILES:
                raise OutputError(f"{dest}: this output would overwrite the {COMMAND_FILES[real][1]} file; nothing written")

    def shown(self, text: str) -> str:
        """``text`` with the run's private files named as their destinations (an error while writing
        names the file the user asked for, never a temporary one)."""
        for dest, tmp in self._temps.items():
            text = text.replace(tmp, dest)
        for folder, staging in self._staging.items():
            text = text.replace(staging, folder)
        return text

    def _rename_all(self, prepared: Sequence[tuple[tuple[int, str | None], str]]) -> None:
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

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        shown = None
        if isinstance(exc, OSError) and self._private_dir and self._private_dir in str(getattr(exc, "filename", "") or ""):
            shown = f"{self.shown(exc.filename)}: cannot be written ({exc.strerror or exc}); previous outputs kept"
        elif isinstance(exc, OutputError) and self._private_dir and self._private_dir in str(exc):
            shown = self.shown(str(exc))
        self.abort()  # after a commit there is nothing left to remove
        if shown is not None:  # the destination the user named, not the private file it was written to
            raise OutputError(shown) from None


class WrittenInPlace:
    """Files and folders a host writes at their destinations *before* a job reads them there, so outside
    the job's ``OutputSet`` (Blender's Publish: the sculpt stage and the training characters beside the
    asset, which its recipe names and the job reads), made all or nothing with the job's set:

        placed = WrittenInPlace([sculpt, training_folder])  # what was there set aside, folders made
        try:
            ...write them, run the job (its OutputSet commits the asset)...
        except BaseException:
            placed.restore()  # the new ones gone, the old ones back, the folders made removed
            raise
        placed.commit()  # the old ones removed

    What is at each path is renamed beside it to a unique hidden name (never copied: instant, and on the
    same filesystem); ``restore`` puts it back exactly, ``commit`` removes it. (A process killed in
    between leaves the hidden ``.NAME.<random>.blendsynth`` beside it: the previous version, whole.)
    """

    def __init__(self, paths: Sequence[str]) -> None:
        self._made: list[str] = []
        self._kept: list[tuple[str, str | None]] = []
        try:
            for path in paths:
                _make_folders(os.path.dirname(os.path.abspath(path)), self._made)
                aside = _unique_name(path) if os.path.lexists(path) else None
                if aside is not None:
                    os.replace(path, aside)
                self._kept.append((path, aside))
        except BaseException:
            self.restore()
            raise

    def restore(self) -> None:
        """Every path as it was: what was written there removed, what was there back, the folders made gone."""
        for path, aside in reversed(self._kept):
            _remove_path(path)
            if aside is not None:
                os.replace(aside, path)
        self._kept = []
        _remove_made(self._made)

    def commit(self) -> None:
        """Keep what was written: what was there before removed."""
        for _, aside in self._kept:
            _remove_path(aside)
        self._kept = []


def _remove_path(path: str | None) -> None:
    """Remove a file, a link or a folder (with what it holds), if there is one."""
    if path is None or not os.path.lexists(path):
        return
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path)
    else:
        os.unlink(path)
