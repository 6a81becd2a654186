"""The one place that imports OpenImageIO, turning its False returns into exceptions.

OpenImageIO does not raise: a failed write returns False and ``geterror()``
says why; a missing file gives a buffer with ``has_error``. Every call here is
checked. EXR files store channels in their own order (RGBA first, then
alphabetical), so channels are always read back by name.
"""

from __future__ import annotations

import os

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
    os.replace(tmp, path)


def _check_readable(path: str) -> None:
    """A regular, readable file (a FIFO or a device would block OpenImageIO forever)."""
    problem = unreadable_file(path, "an image file")
    if problem:
        raise InputError(problem)


def image_header(path: str) -> tuple[int, int, int]:
    """(width, height, channels) of an image file, from its header alone (no pixels read)."""
    _check_readable(path)
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(f"{path}: OpenImageIO cannot read it: {oiio.geterror()}")
    try:
        spec = inp.spec()
        return int(spec.width), int(spec.height), int(spec.nchannels)
    finally:
        inp.close()


def read_image(path: str) -> tuple[np.ndarray, list[str]]:
    """(h, w, c) float32 pixels and their channel names."""
    _check_readable(path)
    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise InputError(f"{path}: OpenImageIO cannot read it: {buf.geterror()}")
    px = buf.get_pixels(oiio.FLOAT)
    if px is None or buf.has_error:
        raise InputError(f"{path}: OpenImageIO cannot read its pixels: {buf.geterror()}")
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
