"""Opening stages, and the files they read: USD's diagnostics kept off the terminal, crate files read
rather than mapped, and each layer's signature on disk (a file changed since it was read must not be
read from again)."""

from __future__ import annotations

import contextlib
import os
import re
import sys
from collections.abc import Callable, Iterator, Mapping
from typing import TypeAlias

from pxr import Sdf, Tf, Usd

from ..errors import StageError, file_kind, unreadable_file

#: (device, inode, size, mtime in ns) of a file as it was read
FileSignature: TypeAlias = tuple[int, int, int, int]


def stage_files(stage: Usd.Stage) -> list[str]:
    """The real paths of the layers on disk a stage uses (not the session or anonymous layers)."""
    return sorted({os.path.realpath(layer.realPath) for layer in stage.GetUsedLayers() if layer.realPath})


def reload_from_disk(stage: Usd.Stage, what: str = "layer") -> None:
    """Re-read every layer on disk ``stage`` uses; one StageError for a layer gone or not parsing now."""
    with quiet_native_stderr(), crate_files_read_not_mapped():
        for layer in stage.GetUsedLayers():
            if not layer.realPath:  # the session layer, anonymous layers: nothing on disk
                continue
            if not os.path.exists(layer.realPath):
                raise StageError(f"{layer.realPath}: {what} is gone")
            kind = file_kind(layer.realPath)
            if kind:  # (a FIFO or a device would block the reload for ever)
                raise StageError(f"{layer.realPath}: {what} is {kind}, not a file")
            try:
                ok = layer.Reload(force=True)
            except Tf.ErrorException as e:  # the file does not parse (saved half-way)
                raise StageError(f"{layer.realPath}: USD cannot read it now: {usd_error_text(e)}") from None
            if not ok:
                raise StageError(f"{layer.realPath}: USD cannot read it now (saved half-way?)")


def usd_error_text(err: Exception) -> str:
    """The human part of a Tf.ErrorException (the quoted message of its first error), without
    USD's internal names (``parse error matching pxrInternal_v0_26_11__pxrReserved___pegtl::internal::eof``)."""
    text = str(err).strip()
    found = text.splitlines()[0] if text else type(err).__name__
    for line in text.splitlines():
        if " : '" in line:
            found = line.split(" : '", 1)[1].rstrip("'").strip()
            break
    found = re.sub(r"parse error matching \S+ at", "parse error at", found)
    return re.sub(r"pxrInternal_v[0-9_]+__pxrReserved__\w*?::", "", found)


@contextlib.contextmanager
def quiet_native_stderr() -> Iterator[None]:
    """USD's C++ diagnostics go straight to file descriptor 2. What matters in them
    (composition errors, validation findings) blendsynth reports itself, in one
    line, so keep them off the user's terminal while USD works."""
    with native_output_dropped(2):
        yield


@contextlib.contextmanager
def native_output_dropped(fd: int, flush: Callable[[], None] | None = None) -> Iterator[None]:
    """Within: what native code writes to file descriptor ``fd`` (1, 2) goes nowhere; ``flush()``
    (the C library's ``fflush``, for a buffered stdout) runs before the descriptor is back."""
    (sys.stdout if fd == 1 else sys.stderr).flush()
    saved = os.dup(fd)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), fd)
        try:
            yield
        finally:
            if flush is not None:
                flush()
            os.dup2(saved, fd)
            os.close(saved)


@contextlib.contextmanager
def crate_files_read_not_mapped() -> Iterator[None]:
    """Within the block, USD reads the .usdc files it opens with pread instead of mapping them.

    A mapped crate file's pages count in the process's memory for as long as the layer is
    open (a studio job touching 16,000 shapes: gigabytes), its arrays are views of the file
    (zero-copy), and a file changed or truncated in place under the mapping reads garbage or
    raises a Bus error. USD reads the setting at each crate file it opens, so it is set only
    around blendsynth's own opens (a host's stages keep the host's choice).
    """
    old = os.environ.get(PREAD_SETTING)
    os.environ[PREAD_SETTING] = "1"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(PREAD_SETTING, None)
        else:
            os.environ[PREAD_SETTING] = old


#: USD's setting (read by ``CrateFile::CreateNew``) that reads .usdc files with pread.
PREAD_SETTING = "USDC_USE_PREAD"


def open_stage(path: str) -> Usd.Stage:
    """Open a stage read-only in spirit (we never save it), or raise StageError."""
    problem = unreadable_file(path, "a USD file")
    if problem:
        raise StageError(problem)
    try:
        with quiet_native_stderr(), crate_files_read_not_mapped():
            stage = Usd.Stage.Open(path, Usd.Stage.LoadAll)
    except Tf.ErrorException as e:
        raise StageError(f"{path}: USD cannot open it: {usd_error_text(e)}") from None
    if stage is None:
        raise StageError(f"{path}: USD cannot open it")
    return stage


def composition_errors(stage: Usd.Stage, prim_path: Sdf.Path) -> list[str]:
    """Composition errors (unresolvable references, payloads, sublayers) at or below a prim."""
    out = []
    with quiet_native_stderr():
        errors = stage.GetCompositionErrors()
    for err in errors:
        site = getattr(err, "rootSite", None)
        path = getattr(site, "path", None)
        if path is None or path.HasPrefix(prim_path) or prim_path.HasPrefix(path):
            out.append(str(err).strip())
    return out


def file_signature(path: str) -> FileSignature | None:
    """(device, inode, size, mtime) of a file, or None when it is gone."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def layer_signatures(stage: Usd.Stage) -> Mapping[str, FileSignature | None]:
    """{real path: file_signature} of every layer on disk a stage uses (None: gone already)."""
    return {os.path.realpath(layer.realPath): file_signature(layer.realPath) for layer in stage.GetUsedLayers() if layer.realPath}
