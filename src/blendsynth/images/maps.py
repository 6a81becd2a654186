"""Per-vertex data in UV space: baked maps, and region masks painted there.

UVs arrive as "UV points" with the triangles between them: for vertex UVs a
UV point per vertex; for faceVarying UVs (indexed or not) a UV point per face
corner, so a vertex on a UV seam has a point on each side and nothing is
interpolated across the seam. Pixels that no triangle covers get alpha 0 and
zero values (no dilation): nothing bleeds across seams.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, unreadable_file
from ..outputs import BAKE_SUFFIXES
from ..palette import blended_colours, heat
from . import oiio
from .raster import rasterize

#: Reserved EXR channel names; a character with one of these names gets a "char_" prefix.
RESERVED_CHANNELS = ("A", "dominant", "residual")
#: Smallest region mask accepted (pixels per side).
MIN_MASK_SIZE = 16
#: Largest mask side read: a mask is sampled once per vertex, so 8192 pixels is finer than
#: any mesh's UVs need, and 16384^2 float RGB took 9.7 GB to read.
MAX_MASK_SIZE = 8192


@dataclass(frozen=True)
class UVLayout:
    """uv : (m, 2) UV points; tris : (T, 3) indices into them; vertex : (m,) the mesh vertex of each point."""

    uv: np.ndarray
    tris: np.ndarray
    vertex: np.ndarray

    def vertex_uv(self, n_points: int) -> np.ndarray:
        """(n, 2) one UV per vertex (its first UV point; NaN for vertices with none)."""
        out = np.full((n_points, 2), np.nan)
        verts, first = np.unique(self.vertex, return_index=True)
        out[verts] = self.uv[first]
        return out


def channel_names(characters: list[str]) -> list[str]:
    out = []
    for c in characters:
        name = c.replace(".", "_")
        out.append(f"char_{name}" if name in RESERVED_CHANNELS or name in "RGB" else name)
    return out


def bake(
    layout: UVLayout, weights: np.ndarray, residual: np.ndarray, characters: list[str], resolution: int
) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray]:
    """Rasterize per-vertex weights and residual into UV space.

    Returns (exr pixels (r, r, K + 3), exr channel names, dominant RGBA, residual RGBA).
    """
    r = int(resolution)
    xy = np.stack([layout.uv[:, 0] * r, (1.0 - layout.uv[:, 1]) * r], axis=1)
    frags = rasterize(xy, layout.tris, r, r)
    point_w = weights[layout.vertex]
    point_r = residual[layout.vertex][:, None]
    w_img = frags.interpolate(layout.tris, point_w)
    r_img = frags.interpolate(layout.tris, point_r)[..., 0]
    alpha = frags.covered.astype(np.float64)
    dominant = np.where(frags.covered, np.argmax(w_img, axis=2), 0).astype(np.float64)
    exr = np.concatenate([w_img, dominant[..., None], r_img[..., None], alpha[..., None]], axis=2)
    names = channel_names(characters) + ["dominant", "residual", "A"]
    flat_w = w_img.reshape(-1, w_img.shape[2])
    dom_rgb = blended_colours(flat_w).reshape(r, r, 3)
    top = float(np.percentile(residual, 99)) if residual.size else 1.0
    res_rgb = heat(r_img.ravel(), top or 1.0).reshape(r, r, 3)
    dom = np.concatenate([dom_rgb * alpha[..., None], alpha[..., None]], axis=2)
    res = np.concatenate([res_rgb * alpha[..., None], alpha[..., None]], axis=2)
    return exr, names, dom, res


def write_maps(
    out_dir: str, stem: str, layout: UVLayout, weights: np.ndarray, residual: np.ndarray, characters: list[str], resolution: int
) -> list[str]:
    """Write ``<stem>_maps.exr``, ``<stem>_dominant.png`` and ``<stem>_residual.png``."""
    exr, names, dom, res = bake(layout, weights, residual, characters, resolution)
    paths = [os.path.join(out_dir, f"{stem}_{k}") for k in BAKE_SUFFIXES]  # (declared before any work: outputs.bake_files)
    oiio.write_image(paths[0], exr, names)
    oiio.write_image(paths[1], dom, ["R", "G", "B", "A"], bits="uint8")
    oiio.write_image(paths[2], res, ["R", "G", "B", "A"], bits="uint8")
    return paths


def sample_bilinear(pixels: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(n, c) values of an (h, w, c) image at UV points (v up; rows top to bottom)."""
    h, w, c = pixels.shape
    x = np.clip(uv[:, 0] * w - 0.5, 0, w - 1)
    y = np.clip((1.0 - uv[:, 1]) * h - 0.5, 0, h - 1)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = pixels[y0, x0] * (1 - fx) + pixels[y0, x1] * fx
    bottom = pixels[y1, x0] * (1 - fx) + pixels[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


#: The option that gives each kind of mask, for messages.
MASK_OPTIONS = {"region mask": "--region-mask", "lock mask": "--lock-mask"}


def mask_header(path: str, what: str) -> tuple[int, int, int]:
    """(side, channels, bytes per channel as stored) of a mask image, checked from its header
    before any pixel is read: square, at least MIN_MASK_SIZE and at most MAX_MASK_SIZE pixels."""
    problem = unreadable_file(path, "an image file", MASK_OPTIONS.get(what))
    if problem:  # (named by its option: "m.png (--lock-mask): no such file")
        raise InputError(problem)
    w, h, c, b = oiio.image_format(path)
    if h != w or h < MIN_MASK_SIZE:
        raise InputError(
            f"{path}: a {what} must be square and at least {MIN_MASK_SIZE} pixels (UV space is the unit square); it is {w}x{h}"
        )
    if h > MAX_MASK_SIZE:
        raise InputError(
            f"{path}: a {what} of {w}x{h} pixels is larger than the {MAX_MASK_SIZE}x{MAX_MASK_SIZE} blendsynth reads "
            f"(it would need {mask_bytes(w, c, b) / 1e9:.1f} GB); scale it down, it is sampled once per vertex"
        )
    return w, c, b


#: Bytes per pixel and channel a mask takes while it is read and sampled, besides its stored
#: format's: the float32 pixels (4), the finiteness test's booleans (1) and OpenImageIO's and
#: numpy's temporaries (about 2); measured at 4096^2 with 1-16 channels of 8-bit PNG and TIFF,
#: half and float EXR: (c (b + 7) + 4) bytes a pixel is 0.97-1.2x the peak each added to a job,
#: 2x for a one-channel mask (whose grey plane is a view); bench/scaling.py's masks rows.
MASK_CHANNEL_BYTES = 7
#: ... and per pixel for the grey plane.
MASK_GREY_BYTES = 4


def mask_bytes(side: int, channels: int, channel_bytes: int = 4) -> int:
    """Memory a mask of side x side x channels (each ``channel_bytes`` as stored) takes while it is
    read and sampled: OpenImageIO's buffer of the stored pixels, their float32 copy, the
    finiteness test and the grey plane (see MASK_CHANNEL_BYTES)."""
    return side * side * (channels * (channel_bytes + MASK_CHANNEL_BYTES) + MASK_GREY_BYTES)


def read_mask(path: str, what: str) -> tuple[np.ndarray, list[str]]:
    """A mask image's pixels and channel names, refused unless its header passes ``mask_header``
    and every pixel is finite (a NaN would silently read as "not painted")."""
    mask_header(path, what)
    px, chans = oiio.read_image(path)
    finite = np.isfinite(px).all(axis=2)
    if not finite.all():
        y, x = np.unravel_index(int(np.argmin(finite)), finite.shape)
        raise InputError(
            f"{path}: the {what} has {int((~finite).sum())} pixels that are not finite (NaN or inf; first at x={x}, "
            f"y={y}); paint values from 0 to 1"
        )
    return px, chans


def grey_at(px: np.ndarray, vertex_uv: np.ndarray) -> np.ndarray:
    """(n,) the mask's grey (mean of RGB, or its one channel) at each vertex's UV."""
    grey = px[..., :3].mean(axis=2, keepdims=True) if px.shape[2] >= 3 else px[..., :1]
    return sample_bilinear(grey, np.nan_to_num(vertex_uv))[:, 0]


def allowances_from_mask(path: str, characters: list[str], vertex_uv: np.ndarray, region_character: str | None = None) -> np.ndarray:
    """(n, K) how much each character may be used at each vertex, from a mask image.

    Two formats (see the README):
    - channels named after characters (EXR, any subset, optional "A"): the
      channel's value in [0, 1] is how much that character is allowed there;
      characters without a channel stay allowed; where "A" is 0 nothing is constrained;
    - a greyscale image with ``region_character``: grey g means "this region
      must come from that character" with strength g (the others get 1 - g).
    Vertices without UVs are unconstrained.
    """
    px, chans = read_mask(path, "region mask")
    n, k = len(vertex_uv), len(characters)
    has_uv = np.isfinite(vertex_uv).all(axis=1)
    allowed = np.ones((n, k))
    if region_character is not None:
        if region_character not in characters:
            raise InputError(f"{path}: --region-character {region_character!r} is not a training character ({', '.join(characters)})")
        g = np.clip(grey_at(px, vertex_uv), 0, 1)
        j = characters.index(region_character)
        allowed[:] = (1 - g)[:, None]
        allowed[:, j] = 1.0
    else:
        names = channel_names(characters)
        hits = {c: names.index(c) for c in chans if c in names}
        if not hits:
            raise InputError(
                f"{path}: no channel is named after a training character (channels: {', '.join(chans)}; "
                f"characters: {', '.join(characters)}); rename the channels or pass --region-character NAME for a greyscale mask"
            )
        vals = np.clip(sample_bilinear(px, np.nan_to_num(vertex_uv)), 0, 1)
        for c, j in hits.items():
            allowed[:, j] = vals[:, chans.index(c)]
        if "A" in chans:
            a = vals[:, chans.index("A")][:, None]
            allowed = a * allowed + (1 - a)
    allowed[~has_uv] = 1.0
    if np.any(allowed.max(axis=1) <= 0):
        bad = int(np.argmax(allowed.max(axis=1) <= 0))
        raise InputError(f"{path}: the mask forbids every character at vertex {bad}; allow at least one everywhere")
    return allowed


def locked_from_mask(path: str, vertex_uv: np.ndarray) -> np.ndarray:
    """(n,) bool: the vertices a --lock-mask keeps (greyscale, painted in UV space like
    the region masks; locked where the mask is at least half white). Vertices
    without UVs are never locked."""
    px, _ = read_mask(path, "lock mask")
    return (grey_at(px, vertex_uv) >= 0.5) & np.isfinite(vertex_uv).all(axis=1)
