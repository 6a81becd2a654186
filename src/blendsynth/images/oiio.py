"""The one place that imports OpenImageIO, turning its False returns into exceptions.

OpenImageIO does not raise: a failed write returns False and ``geterror()``
says why; a missing file gives a buffer with ``has_error``. Every call here is
checked. EXR files store channels in their own order (RGBA first, then
alphabetical), so channels are always read back by name. libpng prints its own
errors and warnings to file descriptor 2 besides the error OpenImageIO returns:
reads keep them off the terminal (``_libpng_quiet``) and errors are one line.
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
import re
import sys
import tempfile
import threading
from typing import IO

import numpy as np
import OpenImageIO as oiio

from ..errors import InputError, OutputError, unreadable_file


def write_image(path: str, pixels: np.ndarray, channels: list[str] | None = None, bits: str | None = None) -> None:
    """Write (h, w, c) float pixels; ``bits`` "uint8" for PNG-style 8-bit, default float (EXR)."""
    pixels = np.ascontiguousarray(pixels, dtype=np.float32)
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, "float")
    if channels is not None:
        if len(channels) != c:
            raise ValueError(f"{len(channels)} channel names for {c} channels")
        spec.channelnames = tuple(channels)
        if "A" in channels:
            spec.alpha_channel = channels.index("A")
    if path.lower().endswith(".exr"):
        spec.attribute("compression", "zip")  # lossless; float maps compress ~5x
    buf = oiio.ImageBuf(spec)
    if not buf.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, c), pixels):
        raise OutputError(f"{path}: could not fill the image: {buf.geterror()}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
        raise OutputError(f"{path}: the folder {folder} does not exist or is not writable")
    tmp = os.path.join(folder, f".{os.path.basename(path)}.tmp{os.path.splitext(path)[1]}")
    ok = buf.write(tmp, bits) if bits else buf.write(tmp)
    if not ok:
        err = buf.geterror()
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise OutputError(f"{path}: OpenImageIO could not write it: {err}")
    try:
        verify_written(tmp, w, h, c, shown=path)
    except OutputError:
        os.unlink(tmp)
        raise
    os.replace(tmp, path)


#: The eight bytes every PNG file starts with.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_problem(path: str) -> str | None:
    """What is wrong with a PNG file's chunks (a length past the end, a CRC that does not match, no
    IEND), or None: libpng's writer reports no error on a full disk (a 4096^2 map cut at 1 MB came
    back as success), so every chunk is walked and its CRC checked; zlib's CRC runs at GB/s, far
    cheaper than decoding the rows again."""
    with open(path, "rb") as f:
        if f.read(8) != PNG_SIGNATURE:
            return "not a PNG file"
        while True:
            head = f.read(8)
            if len(head) < 8:
                return "it ends before its last chunk (IEND)"
            length, kind = struct.unpack(">I4s", head)
            crc = zlib.crc32(kind)
            left = length
            while left:
                block = f.read(min(left, 1 << 20))
                if not block:
                    return f"its {kind.decode('latin-1')} chunk is cut short"
                crc = zlib.crc32(block, crc)
                left -= len(block)
            tail = f.read(4)
            if len(tail) < 4 or struct.unpack(">I", tail)[0] != crc:
                return f"its {kind.decode('latin-1')} chunk is cut short or corrupt (CRC)"
            if kind == b"IEND":
                return None


def png_damage(path: str) -> str | None:
    """What is wrong with a PNG file's chunks (``_png_problem``: cut short, a CRC that does not
    match), or None, also for any file that is not a PNG. The walk is cheap (no decoding): run on
    every input PNG when a plan reads the headers, so a truncated or corrupt texture is known
    before any work, not as a read error after the solve."""
    _check_readable(path)
    with open(path, "rb") as f:
        if f.read(8) != PNG_SIGNATURE:
            return None
    return _png_problem(path)


def verify_written(path: str, width: int, height: int, channels: int, shown: str | None = None) -> None:
    """Raise OutputError (naming ``shown``, else ``path``) unless the image just written at
    ``path`` is whole: not empty, its header reads back as width x height x channels, and its last
    row reads (a PNG: every chunk's CRC and its IEND, see ``_png_problem``). A full disk or a
    failed device leaves a file that looks written; this is what catches it before a commit."""
    shown = shown or path
    try:
        size = os.path.getsize(path)
    except OSError as e:
        raise OutputError(f"{shown}: cannot be written ({e.strerror}); previous outputs kept") from None
    if size == 0:
        raise OutputError(f"{shown}: cannot be written (the file came out empty: is the disk full?); previous outputs kept")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        oiio.geterror()  # (cleared: the message below says what matters)
        raise OutputError(f"{shown}: cannot be written (it does not read back: is the disk full?); previous outputs kept")
    try:
        spec = inp.spec()
        if (spec.width, spec.height, spec.nchannels) != (width, height, channels):
            raise OutputError(
                f"{shown}: cannot be written (it reads back as {spec.width}x{spec.height}x{spec.nchannels}, "
                f"not {width}x{height}x{channels}); previous outputs kept"
            )
        if path.lower().endswith(".png"):
            problem = _png_problem(path)
        elif spec.tile_width > 0:
            y0 = (height - 1) // spec.tile_height * spec.tile_height
            last = inp.read_tiles(0, 0, 0, width, y0, height, 0, 1, 0, channels, oiio.FLOAT)
            problem = None if last is not None else f"its last tiles do not read back: {inp.geterror()}"
        else:
            last = inp.read_scanlines(0, 0, height - 1, height, 0, 0, channels, oiio.FLOAT)
            problem = None if last is not None else f"its last row does not read back: {inp.geterror()}"
    finally:
        inp.close()
    if problem:
        raise OutputError(f"{shown}: cannot be written ({problem}: is the disk full?); previous outputs kept")


#: The lines libpng prints itself (its default handlers, after OpenImageIO's have kept the message).
_LIBPNG_LINE = re.compile(rb"^libpng (error|warning)\b")


class _Fd2Capture:
    """File descriptor 2 sent to a temporary file while any thread reads an image (reads run side by
    side on the texture threads: the first in redirects, the last out restores), then what was
    written there put back on the real descriptor 2, except libpng's own lines."""

    def __init__(self):
        self._lock = threading.Lock()
        self._depth = 0
        self._saved: int | None = None
        self._file: IO[bytes] | None = None

    @contextlib.contextmanager
    def __call__(self):
        with self._lock:
            if self._depth == 0:
                sys.stderr.flush()
                self._file = tempfile.TemporaryFile()
                self._saved = os.dup(2)
                os.dup2(self._file.fileno(), 2)
            self._depth += 1
        try:
            yield
        finally:
            with self._lock:
                self._depth -= 1
                if self._depth == 0:
                    self._restore()

    def _restore(self) -> None:
        sys.stderr.flush()
        f, saved = self._file, self._saved
        assert f is not None and saved is not None, "restored by the last one out after the first one in"
        os.dup2(saved, 2)
        os.close(saved)
        self._file = self._saved = None
        f.seek(0)
        rest = b"".join(line for line in f.read().splitlines(keepends=True) if not _LIBPNG_LINE.match(line))
        f.close()
        if rest:  # (another thread's lines, written while a read ran)
            os.write(2, rest)


_libpng_quiet = _Fd2Capture()


def _one_line(text: str) -> str:
    """An OpenImageIO error (several lines when libpng adds its own) as one line, repeats dropped."""
    parts = []
    for line in str(text).splitlines():
        line = line.strip()
        if line and line not in parts:
            parts.append(line)
    return "; ".join(parts) or "no reason given"


#: The largest magnitude a texel of a colour, normal or roughness map is taken to hold: half-float's
#: largest (65504), so every half EXR is in range and an HDR colour far above 1 still is; a larger
#: finite value (3e38 in every texel of a float EXR) overflows the blend's pyramid into NaN, so it is
#: refused as NaN and inf are (``ImageRows`` with ``finite=True``).
MAX_TEXEL = 65504.0
#: How such texels are named in messages.
NOT_FINITE = f"not finite or beyond +-{MAX_TEXEL:g}"


class NonFiniteTexels(InputError):
    """A float image with NaN, inf or texels beyond +-``MAX_TEXEL`` (``ImageRows`` with
    ``finite=True``); ``x``, ``y`` the first."""

    def __init__(self, path: str, x: int, y: int):
        self.path, self.x, self.y = path, x, y
        super().__init__(f"{path}: has texels that are {NOT_FINITE} (the first at x={x}, y={y})")


class RowsUnreadable(InputError):
    """Rows ``y0``-``y1`` of an image file (``ImageRows``) that do not decode: ``reason`` OpenImageIO's."""

    def __init__(self, path: str, y0: int, y1: int, reason: str):
        self.path, self.y0, self.y1, self.reason = path, y0, y1, reason
        super().__init__(f"{path}: OpenImageIO could not read rows {y0}-{y1}: {reason}")


def _check_readable(path: str) -> None:
    """A regular, readable file (a FIFO or a device would block OpenImageIO forever)."""
    problem = unreadable_file(path, "an image file")
    if problem:
        raise InputError(problem)


def image_header(path: str) -> tuple[int, int, int]:
    """(width, height, channels) of an image file, from its header alone (no pixels read)."""
    return image_format(path)[:3]


def image_format(path: str) -> tuple[int, int, int, int]:
    """(width, height, channels, bytes per channel as stored) of an image file, from its header alone."""
    _check_readable(path)
    with _libpng_quiet():
        inp = oiio.ImageInput.open(path)
        if inp is None:
            raise InputError(f"{path}: OpenImageIO cannot read it: {_one_line(oiio.geterror())}")
        try:
            spec = inp.spec()
            return int(spec.width), int(spec.height), int(spec.nchannels), int(spec.format.size())
        finally:
            inp.close()


def read_image(path: str) -> tuple[np.ndarray, list[str]]:
    """(h, w, c) float32 pixels and their channel names."""
    _check_readable(path)
    with _libpng_quiet():
        buf = oiio.ImageBuf(path)
        if buf.has_error:
            raise InputError(f"{path}: OpenImageIO cannot read it: {_one_line(buf.geterror())}")
        px = buf.get_pixels(oiio.FLOAT)
        if px is None or buf.has_error:
            raise InputError(f"{path}: OpenImageIO cannot read its pixels: {_one_line(buf.geterror())}")
    px = np.asarray(px, dtype=np.float32)
    if px.ndim == 2:
        px = px[:, :, None]
    return px, list(buf.spec().channelnames)


def draw_text(pixels: np.ndarray, items: list[tuple[int, int, str, int, tuple]]) -> bool:
    """Draw text onto (h, w, c) pixels in place: items are (x, y baseline, text, size, rgb).

    Returns False (pixels unchanged) when no font is available, so callers can
    fall back to unlabelled images.
    """
    h, w, c = pixels.shape
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, c, "float"))
    buf.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, c), np.ascontiguousarray(pixels, dtype=np.float32))
    for x, y, text, size, rgb in items:
        colour = tuple(rgb) + (1.0,) * (c - len(rgb))
        if not oiio.ImageBufAlgo.render_text(buf, int(x), int(y), text, int(size), "", colour[:c]):
            return False
    pixels[:] = np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(h, w, c)
    return True


#: zlib level of the PNG files written (1: fastest compression).
PNG_LEVEL = 1
#: The PNG row filter of the files written: Sub (libpng's PNG_FILTER_SUB).
PNG_FILTER = 16
#: Pixel formats kept when a composed map is written in its characters' format.
_FORMATS = {"uint8": "uint8", "uint16": "uint16", "half": "half", "float": "float"}
_NATIVE = {"uint8": (np.uint8, 1.0 / 255.0), "uint16": (np.uint16, 1.0 / 65535.0), "half": (np.float16, 1.0), "float": (np.float32, 1.0)}


class ImageRows:
    """Rows of an image file read in order, as float32 (h, w, c): ``rows(y0, y1)`` for bands that
    move down the image and may overlap the last one. The last ``keep`` rows read are kept in the
    file's own pixel type, so an overlap is not read again (a PNG is decoded once, top to bottom).
    Any file OpenImageIO reads, tiled or scanline. ``finite``: the rows of a float or half file are
    checked as they are read, each once (``NonFiniteTexels`` at the first NaN, inf or texel beyond
    +-``MAX_TEXEL``); integer files cannot hold one."""

    def __init__(self, path: str, keep: int = 0, finite: bool = False):
        _check_readable(path)
        self.path = path
        with _libpng_quiet():
            image = oiio.ImageInput.open(path)
        if image is None:
            raise InputError(f"{path}: OpenImageIO cannot read it: {_one_line(oiio.geterror())}")
        self._in: oiio.ImageInput | None = image  # (None once closed)
        spec = image.spec()
        self.width, self.height, self.channels = int(spec.width), int(spec.height), int(spec.nchannels)
        self.channel_names = list(spec.channelnames)
        self.format = _FORMATS.get(str(spec.format), "float")
        self._type, self._unit = _NATIVE[self.format]
        self._desc = {"uint8": oiio.UINT8, "uint16": oiio.UINT16, "half": oiio.HALF, "float": oiio.FLOAT}[self.format]
        self.tiled = spec.tile_width > 0
        self.finite = finite and self.format in ("half", "float")
        self.keep = keep
        self._blocks: list[tuple[int, np.ndarray]] = []  # the rows kept, in the file's type: (first row, rows), contiguous

    def _read(self, y0: int, y1: int) -> np.ndarray:
        if y1 <= y0:
            return np.zeros((0, self.width, self.channels), self._type)
        image = self._in
        if image is None:
            raise ValueError(f"{self.path}: rows {y0}-{y1} asked for after close()")
        with _libpng_quiet():
            if self.tiled:
                px = image.read_tiles(0, 0, 0, self.width, y0, y1, 0, 1, 0, self.channels, self._desc)
            else:
                px = image.read_scanlines(0, 0, y0, y1, 0, 0, self.channels, self._desc)
        if px is None:
            raise RowsUnreadable(self.path, y0, y1, _one_line(image.geterror()))
        px = np.asarray(px, dtype=self._type).reshape(y1 - y0, self.width, self.channels)
        if self.finite:
            finite = (np.abs(px) <= MAX_TEXEL).all(axis=2)  # (False for NaN and inf too)
            if not finite.all():
                y, x = np.unravel_index(int(np.argmin(finite)), finite.shape)
                raise NonFiniteTexels(self.path, int(x), int(y0 + y))
        return px

    def rows(self, y0: int, y1: int) -> np.ndarray:
        """Rows y0..y1 as float32. Rows the reader keeps (the last ``keep`` read from the file, over
        however many requests: a band's overlap read in chunks) are not read again; rows past them
        are read from where the file was read to; rows before them, again from the file."""
        start = self._blocks[0][0] if self._blocks else 0
        end = self._blocks[-1][0] + len(self._blocks[-1][1]) if self._blocks else 0
        if not self._blocks or y0 < start or y0 > end:  # nothing kept to continue from: read afresh
            self._blocks = []
            parts = [self._read(y0, y1)]
            self._keep_block(y0, parts[0])
            return self._converted(parts)
        parts = [rows[max(y0, at) - at : min(y1, at + len(rows)) - at] for at, rows in self._blocks if at + len(rows) > y0 and at < y1]
        if y1 > end:
            new = self._read(end, y1)
            parts.append(new)
            self._keep_block(end, new)
        return self._converted(parts)

    def _keep_block(self, at: int, rows: np.ndarray) -> None:
        """Keep rows read from the file (starting at row ``at``), and drop the oldest blocks past ``keep`` rows."""
        if not self.keep or not len(rows):
            return
        if len(rows) >= self.keep:  # (a copy: a view would keep the whole read alive)
            self._blocks = [(at + len(rows) - self.keep, rows[len(rows) - self.keep :].copy())]
            return
        self._blocks.append((at, rows))
        total = sum(len(r) for _, r in self._blocks)
        while total - len(self._blocks[0][1]) >= self.keep:
            total -= len(self._blocks.pop(0)[1])

    def _converted(self, parts: list[np.ndarray]) -> np.ndarray:
        """The rows ``parts`` (in the file's type) as one float32 array in [0, 1] for integer files
        (converted into it directly: no joined copy in the file's type)."""
        out = np.empty((sum(len(p) for p in parts), self.width, self.channels), np.float32)
        at = 0
        for part in parts:
            if self._unit != 1.0:
                np.multiply(part, np.float32(self._unit), out=out[at : at + len(part)], casting="unsafe")
            else:
                out[at : at + len(part)] = part
            at += len(part)
        return out

    def close(self) -> None:
        if self._in is not None:
            self._in.close()
            self._in = None


#: Rows read at a time when a whole file is checked (``first_non_finite``).
_CHECK_ROWS = 256


def first_non_finite(path: str, integer_files: bool = False) -> NonFiniteTexels | None:
    """The first NaN, inf or texel beyond +-``MAX_TEXEL`` of an image file (None: every texel in
    range), its rows read once in bands; an integer file (which cannot hold one) is read only with
    ``integer_files``, so that a file that cannot be decoded is an InputError."""
    rows = ImageRows(path, finite=True)
    try:
        if rows.finite or integer_files:
            for y0 in range(0, rows.height, _CHECK_ROWS):
                rows.rows(y0, min(rows.height, y0 + _CHECK_ROWS))
    except NonFiniteTexels as e:
        return e
    finally:
        rows.close()
    return None


class NonFiniteBand(OutputError):
    """A band handed to ``RowWriter.write`` with a NaN or inf (rows ``y0``-``y1``): never encoded."""

    def __init__(self, path: str, y0: int, y1: int):
        self.path, self.y0, self.y1 = path, y0, y1
        super().__init__(f"{path}: rows {y0}-{y1} came out not finite (NaN or inf); not written")


class RowWriter:
    """An image file written band by band, top to bottom (``write(y0, y1, pixels)``), in the
    given pixel format (``uint8``, ``uint16``, ``half``, ``float``), to ``path`` itself: the
    caller writes into a temporary place (``outputs.OutputSet``). Every band is checked finite
    before it is encoded (``NonFiniteBand``): the last guard of "exit 0: every map finite", where
    the inputs' check (``ImageRows`` with ``finite=True``) missed something the blend did."""

    def __init__(self, path: str, width: int, height: int, channels: int, fmt: str = "float", names: list[str] | None = None):
        self.path = path
        spec = oiio.ImageSpec(width, height, channels, _FORMATS.get(fmt, "float"))
        if names is not None and len(names) == channels:
            spec.channelnames = tuple(names)
            if "A" in names:
                spec.alpha_channel = names.index("A")
        lower = path.lower()
        if lower.endswith(".exr"):
            spec.attribute("compression", "zip")
        elif lower.endswith(".png"):
            # zlib level 1 and the Sub filter on every row instead of libpng's adaptive choice per row:
            # a 4096^2 map written faster and 7-12% larger (decision 019; the figures in decision 018)
            spec.attribute("png:compressionLevel", PNG_LEVEL)
            spec.attribute("png:filter", PNG_FILTER)
        self.size = (width, height, channels)
        out = oiio.ImageOutput.create(path)
        if out is None or not out.open(path, spec):
            raise OutputError(f"{path}: OpenImageIO cannot write it: {oiio.geterror() if out is None else out.geterror()}")
        self._out: oiio.ImageOutput | None = out  # (None once closed)
        self._next = 0

    def write(self, y0: int, y1: int, pixels: np.ndarray) -> None:
        if y0 != self._next:
            raise ValueError(f"bands must come in order: rows {y0}-{y1} after {self._next}")
        pixels = np.ascontiguousarray(pixels, dtype=np.float32)
        if not np.isfinite(pixels).all():  # (an 8-bit file would take NaN as 0 and say nothing)
            raise NonFiniteBand(self.path, y0, y1)
        out = self._out
        if out is None:
            raise ValueError(f"{self.path}: rows {y0}-{y1} written after close()")
        if not out.write_scanlines(y0, y1, 0, pixels):
            raise OutputError(f"{self.path}: OpenImageIO could not write rows {y0}-{y1}: {out.geterror()}")
        self._next = y1

    def close(self) -> None:
        """Finish the file and check it is whole (``verify_written``) when every row was written."""
        if self._out is not None:
            with _libpng_quiet():  # (closed early, when a read failed, libpng says "No IDATs written")
                ok = self._out.close()
            self._out = None
            if not ok:
                raise OutputError(f"{self.path}: OpenImageIO could not finish writing it")
            if self._next == self.size[1]:
                verify_written(self.path, *self.size)
