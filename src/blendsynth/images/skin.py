"""Skin textures composed from the training characters' by the composition's weights.

Each texel takes the characters' weights at its surface point (the per-vertex
weights rasterized through the UV layout) and the characters' maps are blended
band by band (Burt & Adelson's multi-band blend): a Laplacian pyramid of each
character's map, the weights' Gaussian pyramid at every level, so that broad
tones cross a change of mix over a width that grows with the band (no edge
where two skin tones meet) while pores and freckles switch over the width of
the change itself (no ghost of one character's pores over another's). A plain
per-texel mix (``per_texel_mix``) is what this replaces.

Weights are defined where the UV layout covers a texel; elsewhere (the gutters
between UV islands) they are pushed in from the covered texels around, level by
level (normalized convolution), so every texel gets a convex mix.

Normal maps are blended as normals: decoded to tangent-space vectors, blended
band by band, renormalized and encoded again. Scalar maps (roughness) and
colour maps are blended as values, in the files' own encoding.

Large maps are processed in horizontal bands with a margin wide enough for the
coarsest band's filters: memory is bounded by the band, not by the map, and
the result equals the whole-map blend (tested).

Numpy and scipy only; the files are read and written in ``images/oiio.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from ..geometry import kernels
from .raster import rasterize

#: The binomial 5-tap filter of the pyramids (Burt & Adelson).
_KERNEL = np.array([1.0, 4.0, 6.0, 4.0, 1.0], dtype=np.float32) / 16.0
#: The coarsest band of the blend is this fraction of the map's side (2**levels texels): two
#: skin tones meet over about that much of the UV layout whatever the map's resolution
#: (64 texels of a 4096 map, 16 of a 1024 one), pores switch over a texel or two.
COARSEST_BAND = 1.0 / 64.0
#: Rows per band when a map is processed in bands (plus the margin on either side).
BAND_ROWS = 512
#: Below this covered weight, a level's texel takes its weights from the coarser level.
_EMPTY = 1e-6


MAP_KINDS = ("colour", "normal", "scalar")


def levels_for(height: int, width: int) -> int:
    """The blend's levels for a map of this size (``COARSEST_BAND``), at least 1."""
    side = max(height, width)
    return _levels_for((height, width), max(1, int(round(np.log2(max(2.0, side * COARSEST_BAND))))))


def kept_rows(height: int, width: int) -> int:
    """Rows a reader of a map this size keeps between bands (``images.oiio.ImageRows``): two bands'
    overlap, both margins, with the alignment to the coarsest level and a row either side for
    resampling."""
    lv = levels_for(height, width)
    return 2 * margin(lv) + (1 << lv) + 2


def margin(levels: int) -> int:
    """Rows a band needs on either side so that its blend equals the whole map's: the
    reduce reaches 2 samples and the expand 1 at each level, each sample of level l
    2**l texels wide, down and back up."""
    return 4 * (1 << levels)


# ------------------------------------------------------------------ pyramids
# The filters are sums of shifted slices (rows and columns are contiguous runs, unlike a
# generic convolution along the first axis), edges extended by replication; the reduce
# computes only the samples it keeps, the expand its two phases.
def _pad(x: np.ndarray, axis: int, n: int) -> np.ndarray:
    width = [(0, 0)] * x.ndim
    width[axis] = (n, n)
    return np.pad(x, width, mode="edge")


def _take(x: np.ndarray, axis: int, start: int, stop: int | None, step: int = 1) -> np.ndarray:
    index = [slice(None)] * x.ndim
    index[axis] = slice(start, stop, step)
    return x[tuple(index)]


def _as_3d(x: np.ndarray) -> np.ndarray | None:
    """``x`` as a C-ordered float32 (rows, columns, channels) array for the compiled filters, or None."""
    if x.dtype != np.float32 or x.ndim not in (2, 3):
        return None
    return np.ascontiguousarray(x if x.ndim == 3 else x[..., None])


def _reduce_axis(x: np.ndarray, axis: int) -> np.ndarray:
    """The 1-4-6-4-1 filter along ``axis``, keeping every other sample (ceil(n / 2))."""
    k = kernels.get("_pyramid_kernel")
    a = _as_3d(x) if k is not None and axis in (0, 1) else None
    if a is not None:  # the same bits, compiled
        rows, cols, ch = a.shape
        shape = ((rows + 1) // 2, cols, ch) if axis == 0 else (rows, (cols + 1) // 2, ch)
        out = np.empty(shape, np.float32)
        k.reduce(a, out, rows, cols, ch, axis)
        return out if x.ndim == 3 else out[..., 0]
    n = x.shape[axis]
    p = _pad(x, axis, 2)
    m = (n + 1) // 2
    out = _take(p, axis, 2, 2 + 2 * m, 2) * np.float32(6.0)
    out += (_take(p, axis, 1, 1 + 2 * m, 2) + _take(p, axis, 3, 3 + 2 * m, 2)) * np.float32(4.0)
    out += _take(p, axis, 0, 2 * m, 2)
    out += _take(p, axis, 4, 4 + 2 * m, 2)
    out *= np.float32(1.0 / 16.0)
    return out


def _expand_axis(x: np.ndarray, axis: int, n: int) -> np.ndarray:
    """Up by two along ``axis`` to ``n`` samples: the 1-4-6-4-1 filter on the samples with zeros
    between them, times 2 (even outputs 1-6-1 / 8, odd ones 1-1 / 2)."""
    k = kernels.get("_pyramid_kernel")
    a = _as_3d(x) if k is not None and axis in (0, 1) else None
    if a is not None:  # the same bits, compiled
        rows, cols, ch = a.shape
        shape = (n, cols, ch) if axis == 0 else (rows, n, ch)
        out = np.empty(shape, np.float32)
        k.expand(a, out, rows, cols, ch, axis, n)
        return out if x.ndim == 3 else out[..., 0]
    m = x.shape[axis]
    p = _pad(x, axis, 1)
    even = (_take(p, axis, 0, m) + _take(p, axis, 2, m + 2)) * np.float32(0.125) + _take(p, axis, 1, m + 1) * np.float32(0.75)
    odd = (_take(p, axis, 1, m + 1) + _take(p, axis, 2, m + 2)) * np.float32(0.5)
    shape = list(x.shape)
    shape[axis] = 2 * m
    out = np.empty(shape, dtype=x.dtype)
    index = [slice(None)] * x.ndim
    index[axis] = slice(0, None, 2)
    out[tuple(index)] = even
    index[axis] = slice(1, None, 2)
    out[tuple(index)] = odd
    return _take(out, axis, 0, n)


def _reduce(x: np.ndarray) -> np.ndarray:
    """One level down: blurred, every other row and column."""
    return _reduce_axis(_reduce_axis(x, 0), 1)


def _expand(x: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """One level up, to ``shape`` (rows, columns)."""
    return _expand_axis(_expand_axis(x, 0, shape[0]), 1, shape[1])


def _levels_for(shape: tuple[int, int], levels: int) -> int:
    """As many levels as asked, while the coarsest keeps at least 2 texels per side."""
    n, side = 0, min(shape)
    while n < levels and side >= 4:
        side = (side + 1) // 2
        n += 1
    return n


def laplacian_pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """Band-pass levels, finest first, and the low-pass residual last; ``collapse`` inverts it exactly."""
    out, cur = [], image
    for _ in range(levels):
        down = _reduce(cur)
        out.append(cur - _expand(down, cur.shape[:2]))
        cur = down
    out.append(cur)
    return out


def collapse(pyramid: list[np.ndarray]) -> np.ndarray:
    cur = pyramid[-1]
    for band in pyramid[-2::-1]:
        cur = band + _expand(cur, band.shape[:2])
    return cur


def band_weight_pyramid(
    weights: np.ndarray, covered: np.ndarray, shape: tuple[int, int], levels: int, factor: int, fallback: np.ndarray | None = None
) -> list[np.ndarray]:
    """The weight pyramid of a map of ``shape`` whose weights were rasterized ``factor`` (2**j)
    times coarser: its levels from j down as ``weight_pyramid`` makes them, the finer ones
    expanded from level j (and kept convex)."""
    j = factor.bit_length() - 1
    shapes = [tuple(shape)]
    for _ in range(levels):
        shapes.append(((shapes[-1][0] + 1) // 2, (shapes[-1][1] + 1) // 2))
    if weights.shape[:2] != shapes[j]:
        raise ValueError(f"weights of {weights.shape[:2]} for level {j} of a {shape} map ({shapes[j]})")
    coarse = weight_pyramid(weights, covered, levels - j, fallback)
    fine = []
    cur = coarse[0]
    for i in range(j - 1, -1, -1):
        cur = _expand(cur, shapes[i])
        np.maximum(cur, 0.0, out=cur)
        cur /= np.maximum(cur.sum(axis=2, keepdims=True), np.float32(1e-12))
        fine.append(cur)
    return fine[::-1] + coarse


def weight_pyramid(weights: np.ndarray, covered: np.ndarray, levels: int, fallback: np.ndarray | None = None) -> list[np.ndarray]:
    """(h, w, K) convex weights at every level, finest first: each level's weights are the
    Gaussian-pyramid average of the covered texels' weights (normalized convolution);
    a texel no covered texel reaches takes the coarser level's weights (push-pull), and
    at the coarsest level ``fallback`` (K,) (default: the covered texels' mean weights)."""
    num = [weights * covered[..., None]]
    den = [covered.astype(np.float32)]
    for _ in range(levels):
        num.append(_reduce(num[-1]))
        den.append(_reduce(den[-1]))
    k = weights.shape[2]
    if fallback is None:
        fallback = weights[covered].mean(axis=0) if covered.any() else np.full(k, 1.0 / k)
    fallback = np.asarray(fallback, dtype=np.float32)
    coarse = np.where(den[-1][..., None] > _EMPTY, num[-1] / np.maximum(den[-1], _EMPTY)[..., None], fallback)
    out = [coarse]
    for n, d in zip(num[-2::-1], den[-2::-1]):
        pulled = _expand(out[-1], n.shape[:2])
        out.append(np.where(d[..., None] > _EMPTY, n / np.maximum(d, _EMPTY)[..., None], pulled))
    out = out[::-1]
    for w in out:  # exact convexity: the filters' rounding and the pull's ringing removed
        np.maximum(w, 0.0, out=w)
        w /= np.maximum(w.sum(axis=2, keepdims=True), np.float32(1e-12))
    return out


# ------------------------------------------------------------------ blends
def _encode(kind: str, pixels: np.ndarray) -> np.ndarray:
    """Map values to what is blended: normals as vectors in [-1, 1], else the values."""
    if kind == "normal":
        return pixels[..., :3] * 2.0 - 1.0
    return pixels


def _decode(kind: str, blended: np.ndarray, channels: int) -> np.ndarray:
    if kind == "normal":
        n = blended / np.maximum(np.linalg.norm(blended, axis=2, keepdims=True), np.float32(1e-8))
        out = n * 0.5 + 0.5
        if channels > 3:  # an alpha or spare channel: blended as a value
            out = np.concatenate([out, np.zeros(out.shape[:2] + (channels - 3,), np.float32)], axis=2)
        return out
    return blended


def _subset(wp: list[np.ndarray], have: Sequence[int] | None) -> list[np.ndarray]:
    """The weight pyramid restricted to the characters ``have`` (those with the map), renormalized
    at every level; where none of them has weight, shared equally among them."""
    if have is None:
        return wp
    idx = np.asarray(have, dtype=np.int64)
    out = []
    for w in wp:
        sub = w[..., idx]
        total = sub.sum(axis=2, keepdims=True)
        out.append(np.where(total > _EMPTY, sub / np.maximum(total, np.float32(_EMPTY)), np.float32(1.0 / len(idx))))
    return out


def blend_with(maps, wp: list[np.ndarray], kind: str = "colour") -> np.ndarray:
    """The multi-band blend of ``maps`` by the weight pyramid ``wp``: a sequence of (h, w, c)
    arrays in [0, 1], one per column of the weights, or ``read(k)`` giving the k-th (called only
    for characters with some weight here: one whose weights are 0 at every level adds exactly
    nothing, so it is not read)."""
    if kind not in MAP_KINDS:
        raise ValueError(f"kind must be one of {', '.join(MAP_KINDS)}, got {kind!r}")
    lv = len(wp) - 1
    get = maps if callable(maps) else maps.__getitem__
    used = [k for k in range(wp[0].shape[2]) if any(w[..., k].any() for w in wp)] or [0]
    acc, channels, rest = None, 0, None
    for k in used:
        m = np.asarray(get(k), dtype=np.float32)
        channels = m.shape[2]
        if kind == "normal" and channels > 3:  # an alpha or spare channel: mixed as a value
            extra = m[..., 3:] * wp[0][..., k : k + 1]
            rest = extra if rest is None else rest + extra
        pyr = laplacian_pyramid(_encode(kind, m), lv)
        if acc is None:
            acc = [band * wl[..., k : k + 1] for band, wl in zip(pyr, wp)]
        else:
            for a, band, wl in zip(acc, pyr, wp):
                a += band * wl[..., k : k + 1]
    out = _decode(kind, collapse(acc), min(channels, 3) if kind == "normal" else channels)
    if rest is not None:
        out = np.concatenate([out, rest], axis=2)
    return np.clip(out, 0.0, 1.0)


def multiband_blend(
    maps: Sequence[np.ndarray], weights: np.ndarray, covered: np.ndarray, kind: str = "colour", levels: int | None = None
) -> np.ndarray:
    """(h, w, c) float32: the characters' ``maps`` ((h, w, c) each, in [0, 1]) blended band by
    band by ``weights`` (h, w, K), defined where ``covered``. ``kind``: "colour", "normal"
    (tangent-space normals, blended as vectors and renormalized) or "scalar"; ``levels``:
    the bands (default ``levels_for`` the map's size)."""
    h, w = maps[0].shape[:2]
    lv = levels_for(h, w) if levels is None else _levels_for((h, w), levels)
    return blend_with(maps, weight_pyramid(np.asarray(weights, np.float32), covered, lv), kind)


def per_texel_mix(maps: Sequence[np.ndarray], weights: np.ndarray, covered: np.ndarray, kind: str = "colour") -> np.ndarray:
    """The plain mix the multi-band blend replaces: each texel the weighted sum of the
    characters' texels (weights pushed into the gutters as the blend's are)."""
    return blend_with(maps, weight_pyramid(np.asarray(weights, np.float32), covered, 0), kind)


# ------------------------------------------------------------------ weights in UV space
@dataclass(frozen=True)
class TexelWeights:
    """The per-vertex weights of a composition, rasterized through a UV layout on demand.

    uv : (m, 2) UV points; tris : (T, 3) triangles of UV points; point_weights : (m, K) the
    weights at each UV point (its vertex's); tile : the UDIM tile's offset (u, v)
    """

    uv: np.ndarray
    tris: np.ndarray
    point_weights: np.ndarray
    tile: tuple[int, int] = (0, 0)

    @property
    def fallback(self) -> np.ndarray:
        """(K,) the weights of texels no UV island reaches: the mean of the points' (the same for every band)."""
        return self.point_weights.mean(axis=0) if len(self.point_weights) else None

    def rows(self, width: int, height: int, y0: int, y1: int, factor: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """((rows, columns, K) weights, (rows, columns) covered) of image rows y0..y1 (row 0 at the
        top, v = 1) of a width x height map, rasterized at 1 / ``factor`` of its resolution (y0 a
        multiple of it): ceil((y1 - y0) / factor) rows of ceil(width / factor) texels, each the
        weights at the centre of the factor x factor texels it stands for."""
        cols, rows = -(-width // factor), -(-(y1 - y0) // factor)
        u = (self.uv[:, 0] - self.tile[0]) * (width / factor)
        v = ((1.0 - (self.uv[:, 1] - self.tile[1])) * height - y0) / factor
        frags = rasterize(np.stack([u, v], axis=1), self.tris, cols, rows)
        out = np.zeros((rows, cols, self.point_weights.shape[1]), np.float32)
        m = frags.covered
        t = self.tris[frags.triangle[m]]
        b = frags.bary[m].astype(np.float32)
        pw = self.point_weights.astype(np.float32)
        out[m] = b[:, 0:1] * pw[t[:, 0]] + b[:, 1:2] * pw[t[:, 1]] + b[:, 2:3] * pw[t[:, 2]]
        return out, m


#: The weights are rasterized at most this many texels on a side (a finer map's finest levels
#: take them expanded): per-vertex weights are linear across each triangle, which spans many
#: texels of a large map, so the finer raster would add time and memory, not information.
WEIGHT_RASTER = 1024


def weight_factor(height: int, width: int, levels: int) -> int:
    """The power of two (at most 2**levels) by which the weights' raster is coarser than the map."""
    f = 1
    while max(height, width) / f > WEIGHT_RASTER and f < (1 << levels):
        f *= 2
    return f


@dataclass
class MapJob:
    """One map to compose: how to read the characters' rows and write the result's.

    read(k, y0, y1) -> (y1 - y0, width, c) rows of the k-th character of ``have``;
    write(y0, y1, pixels) takes consecutive bands, top to bottom; have : which columns
    of the weights (characters) have this map (None: all)
    """

    kind: str
    read: Callable[[int, int, int], np.ndarray]
    write: Callable[[int, int, np.ndarray], None]
    have: Sequence[int] | None = None


def blend_in_bands(
    jobs: Sequence[MapJob],
    weights: TexelWeights,
    width: int,
    height: int,
    levels: int | None = None,
    band_rows: int = BAND_ROWS,
    progress: Callable[[float], None] = lambda fraction: None,
    threads: int = 1,
) -> None:
    """The multi-band blend of every map of ``jobs`` (all ``height`` x ``width``), band by band
    (``threads``: up to that many of a band's maps at once; the same result).

    Each band is blended with ``margin`` rows on either side (aligned to the coarsest
    level), so the result is the whole map's blend bit for bit; the band's weights and
    their pyramid are made once for all the maps, whose characters are read one at a
    time: memory is that of a band, not of the map.
    """
    lv = levels_for(height, width) if levels is None else _levels_for((height, width), levels)
    pad = margin(lv)
    step = 1 << lv
    factor = weight_factor(height, width, lv)
    band = max(band_rows - band_rows % step, step)
    for y0 in range(0, height, band):
        y1 = min(height, y0 + band)
        a0 = max(0, y0 - pad)
        a0 -= a0 % step  # every band's pyramid samples the texels the whole map's does
        a1 = min(height, y1 + pad)
        w, covered = weights.rows(width, height, a0, a1, factor)
        wp = band_weight_pyramid(w, covered, (a1 - a0, width), lv, factor, getattr(weights, "fallback", None))

        def one(job, a0=a0, a1=a1, y0=y0, y1=y1, wp=wp):
            out = blend_with(lambda k: job.read(k, a0, a1), _subset(wp, job.have), job.kind)
            job.write(y0, y1, out[y0 - a0 : y1 - a0])  # each map's bands still in order: a band's maps end before the next's start

        if threads > 1 and len(jobs) > 1:  # the maps of a band side by side (numpy and OpenImageIO release the GIL)
            with ThreadPoolExecutor(min(threads, len(jobs)), thread_name_prefix="blendsynth-texture") as pool:
                list(pool.map(one, jobs))
        else:
            for job in jobs:
                one(job)
        progress(y1 / height)
