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

from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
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
#: Texels per band when a map is processed in bands (plus the margin's rows on either side): 2048
#: rows of a 4096 map, whose margin is 256 rows a side (so its texels are blended 1.25 times,
#: against 2 times with bands of 512 rows), and the memory of a band whatever the map's height.
BAND_TEXELS = 4 << 20


def rows_per_band(width: int, levels: int) -> int:
    """Rows per band of a map ``width`` texels wide blended with ``levels`` bands: ``BAND_TEXELS``
    worth, a multiple of the coarsest level's spacing (at least one)."""
    step = 1 << levels
    rows = max(step, BAND_TEXELS // max(1, width))
    return rows - rows % step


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
    doubled = list(x.shape)
    doubled[axis] = 2 * m
    out = np.empty(doubled, dtype=x.dtype)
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
        band = _expand(down, cur.shape[:2])
        np.subtract(cur, band, out=band)  # (in place of a new array: the same bits)
        out.append(band)
        cur = down
    out.append(cur)
    return out


def collapse(pyramid: list[np.ndarray]) -> np.ndarray:
    cur = pyramid[-1]
    for band in pyramid[-2::-1]:
        up = _expand(cur, band.shape[:2])
        up += band  # (in place of band + up: the same bits)
        cur = up
    return cur


class WeightPyramid:
    """The weights (h, w, K) at every level of a map's pyramid, finest first. The levels from
    ``first`` down are kept for all characters; the finer ones (a map larger than its weights'
    raster) are one character's at a time, expanded from level ``first`` when a blend asks
    for them (``columns``): convex, as an expansion of convex weights is (its filter's taps are
    positive and sum to 1), and never the (h, w, K) arrays of a large map."""

    def __init__(self, kept: list[np.ndarray], shapes: list[tuple[int, int]]):
        self.kept, self.shapes = kept, shapes
        self.first = len(shapes) - len(kept)

    @classmethod
    def of(cls, levels: WeightPyramid | list[np.ndarray]) -> WeightPyramid:
        return levels if isinstance(levels, WeightPyramid) else cls(list(levels), [w.shape[:2] for w in levels])

    @property
    def n_levels(self) -> int:
        return len(self.shapes)

    @property
    def n_characters(self) -> int:
        return self.kept[0].shape[2]

    def columns(self, k: int) -> list[np.ndarray]:
        """The k-th character's weights at every level, finest first (each finer level expanded once)."""
        out = [w[..., k : k + 1] for w in self.kept]
        cur = out[0]
        for i in range(self.first - 1, -1, -1):
            cur = _expand(np.ascontiguousarray(cur), self.shapes[i])
            out.insert(0, cur)
        return out

    def used(self) -> list[int]:
        """The characters with some weight at some level (an expansion of zeros is zeros: the kept
        levels tell); at least the first, so that a blend has a value."""
        return [k for k in range(self.n_characters) if any(w[..., k].any() for w in self.kept)] or [0]

    def subset(self, have: Sequence[int] | None) -> WeightPyramid:
        """The pyramid restricted to the characters ``have`` (those with a map), renormalized at
        every kept level; where none of them has weight, shared equally among them."""
        if have is None or list(have) == list(range(self.n_characters)):  # every character has the map
            return self
        idx = np.asarray(have, dtype=np.int64)
        kept = []
        for w in self.kept:
            sub = w[..., idx]
            total = sub.sum(axis=2, keepdims=True)
            kept.append(np.where(total > _EMPTY, sub / np.maximum(total, np.float32(_EMPTY)), np.float32(1.0 / len(idx))))
        return WeightPyramid(kept, self.shapes)


def band_weight_pyramid(
    weights: np.ndarray, covered: np.ndarray, shape: tuple[int, int], levels: int, factor: int, fallback: np.ndarray | None = None
) -> WeightPyramid:
    """The weight pyramid of a map of ``shape`` whose weights were rasterized ``factor`` (2**j)
    times coarser: its levels from j down as ``weight_pyramid`` makes them, the finer ones
    expanded from level j on demand (``WeightPyramid``)."""
    j = factor.bit_length() - 1
    shapes = [(shape[0], shape[1])]
    for _ in range(levels):
        shapes.append(((shapes[-1][0] + 1) // 2, (shapes[-1][1] + 1) // 2))
    if weights.shape[:2] != shapes[j]:
        raise ValueError(f"weights of {weights.shape[:2]} for level {j} of a {shape} map ({shapes[j]})")
    return WeightPyramid(weight_pyramid(weights, covered, levels - j, fallback), shapes)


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


def _contribution(
    m: np.ndarray, wp: WeightPyramid, k: int, kind: str, owned: bool = False
) -> tuple[list[np.ndarray], np.ndarray | None, int]:
    """(the k-th character's map ``m`` as its weighted Laplacian bands, its spare channels of a
    normal map times its finest weights or None, its channels); ``owned``: ``m`` may be changed."""
    m = np.asarray(m, dtype=np.float32)
    channels = m.shape[2]
    weights = wp.columns(k)
    rest = m[..., 3:] * weights[0] if kind == "normal" and channels > 3 else None
    if owned and kind == "normal" and channels == 3:  # _encode's vectors, in place
        m *= 2.0
        m -= 1.0
        encoded = m
    else:
        encoded = _encode(kind, m)
    pyr = laplacian_pyramid(encoded, wp.n_levels - 1)
    for i, (band, wl) in enumerate(zip(pyr, weights)):
        if np.may_share_memory(band, m):  # no band-pass levels: the map itself, which is the caller's
            pyr[i] = band * wl
        else:
            band *= wl
    return pyr, rest, channels


class _Sum:
    """The characters' contributions added in character order (the same bits however they were made)."""

    def __init__(self, kind: str):
        self.kind = kind
        self.acc: list[np.ndarray] | None = None
        self.rest: np.ndarray | None = None
        self.channels = 0

    def add(self, part: tuple[list[np.ndarray], np.ndarray | None, int]) -> None:
        pyr, rest, self.channels = part
        if self.acc is None:
            self.acc = pyr
        else:
            for a, band in zip(self.acc, pyr):
                a += band
        if rest is not None:
            self.rest = rest if self.rest is None else self.rest + rest

    def result(self) -> np.ndarray:
        kind, channels = self.kind, self.channels
        if self.acc is None:
            raise ValueError("no character has weight here: nothing to blend")
        out = _decode(kind, collapse(self.acc), min(channels, 3) if kind == "normal" else channels)
        if self.rest is not None:
            out = np.concatenate([out, self.rest], axis=2)
        return np.clip(out, 0.0, 1.0)


def blend_with(
    maps: Sequence[np.ndarray] | Callable[[int], np.ndarray], wp: WeightPyramid | list[np.ndarray], kind: str = "colour"
) -> np.ndarray:
    """The multi-band blend of ``maps`` by the weight pyramid ``wp`` (or its levels, finest first): a sequence of (h, w, c)
    arrays in [0, 1], one per column of the weights, or ``read(k)`` giving the k-th (called only
    for characters with some weight here: one whose weights are 0 at every level adds exactly
    nothing, so it is not read)."""
    if kind not in MAP_KINDS:
        raise ValueError(f"kind must be one of {', '.join(MAP_KINDS)}, got {kind!r}")
    get = maps if callable(maps) else maps.__getitem__
    pyramid = WeightPyramid.of(wp)
    total = _Sum(kind)
    for k in pyramid.used():
        total.add(_contribution(get(k), pyramid, k, kind))
    return total.result()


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
    def fallback(self) -> np.ndarray | None:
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
    of the weights (characters) have this map (None: all); fresh : ``read`` gives a new array
    each call, which the blend may then change (saving a copy)
    """

    kind: str
    read: Callable[[int, int, int], np.ndarray]
    write: Callable[[int, int, np.ndarray], None]
    have: Sequence[int] | None = None
    fresh: bool = False


def blend_in_bands(
    jobs: Sequence[MapJob],
    weights: TexelWeights,
    width: int,
    height: int,
    levels: int | None = None,
    band_rows: int | None = None,
    progress: Callable[[float], None] = lambda fraction: None,
    threads: int = 1,
) -> None:
    """The multi-band blend of every map of ``jobs`` (all ``height`` x ``width``), band by band
    (``threads``: up to that many characters of a map read and split into bands at once, and a
    map's band written while the next map's are made; the same result for any).

    Each band is blended with ``margin`` rows on either side (aligned to the coarsest
    level), so the result is the whole map's blend bit for bit; the band's weights and
    their pyramid are made once for all the maps, whose characters' contributions are
    added in character order: memory is that of a band, not of the map.
    """
    lv = levels_for(height, width) if levels is None else _levels_for((height, width), levels)
    pad = margin(lv)
    step = 1 << lv
    factor = weight_factor(height, width, lv)
    band = rows_per_band(width, lv) if band_rows is None else max(band_rows - band_rows % step, step)
    spans = _band_spans(height, band, pad, step)

    def pyramid(i: int) -> WeightPyramid:
        _, _, a0, a1 = spans[i]
        w, covered = weights.rows(width, height, a0, a1, factor)
        return band_weight_pyramid(w, covered, (a1 - a0, width), lv, factor, getattr(weights, "fallback", None))

    pool = ThreadPoolExecutor(threads, thread_name_prefix="blendsynth-texture") if threads > 1 else None
    writing: dict[int, Future[None]] = {}  # each map's last band being written (its bands go in order)
    try:
        coming = None if pool is None else pool.submit(pyramid, 0)
        for i, span in enumerate(spans):
            if coming is None:  # (no pool)
                wp = pyramid(i)
            else:  # the next band's weights made while this band's maps are
                wp = coming.result()
                coming = pool.submit(pyramid, i + 1) if pool is not None and i + 1 < len(spans) else None
            for j, job in enumerate(jobs):
                finish = _map_band(job, wp, span, pool, threads)
                if pool is None:
                    finish()
                    continue
                if j in writing:  # numpy and OpenImageIO release the GIL: the write beside the next map's work
                    writing.pop(j).result()
                writing[j] = pool.submit(finish)
            del wp
            progress(span[1] / height)
        for f in writing.values():
            f.result()
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def _band_spans(height: int, band: int, pad: int, step: int) -> list[tuple[int, int, int, int]]:
    """(y0, y1, a0, a1) of each band: its rows y0..y1 and the rows a0..a1 blended for them
    (``pad`` more on either side, a0 a multiple of ``step``)."""
    spans = []
    for y0 in range(0, height, band):
        y1 = min(height, y0 + band)
        a0 = max(0, y0 - pad)
        a0 -= a0 % step  # every band's pyramid samples the texels the whole map's does
        spans.append((y0, y1, a0, min(height, y1 + pad)))
    return spans


def _map_band(
    job: MapJob, wp: WeightPyramid, span: tuple[int, int, int, int], pool: ThreadPoolExecutor | None, ahead: int
) -> Callable[[], None]:
    """One map's band (``span``: ``_band_spans``): its characters' contributions added in order (up to
    ``ahead`` made at once in ``pool``, if any); returns the band's write, to call once the map's
    previous band is written."""
    y0, y1, a0, a1 = span
    sub = wp.subset(job.have)
    total = _Sum(job.kind)

    def part(k: int) -> tuple[list[np.ndarray], np.ndarray | None, int]:
        return _contribution(job.read(k, a0, a1), sub, k, job.kind, owned=job.fresh)

    if pool is None:
        for k in sub.used():
            total.add(part(k))
    else:
        _in_order(pool, part, sub.used(), total.add, ahead=ahead)

    def finish() -> None:
        job.write(y0, y1, total.result()[y0 - a0 : y1 - a0])

    return finish


def _in_order(pool: ThreadPoolExecutor, make: Callable, items: Sequence, take: Callable, ahead: int) -> None:
    """``take(make(item))`` for every item, in order, with up to ``ahead`` of the ``make`` running in ``pool``."""
    queue: deque[Future] = deque()
    rest = iter(items)
    for item in rest:
        queue.append(pool.submit(make, item))
        if len(queue) >= ahead:
            break
    while queue:
        take(queue.popleft().result())
        for item in rest:
            queue.append(pool.submit(make, item))
            break
