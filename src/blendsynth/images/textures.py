"""The result's skin textures: every map of every mesh composed from the training characters'.

The maps (diffuse colour, normal, roughness: ``stage.materials.MAPS``) of each
mesh are blended by the composition's per-vertex weights, rasterized through the
mesh's UV layout, band by band (``images.skin``). A map some characters lack is
composed from those that have it (their weights renormalized), as expressions
are; a mesh whose characters have no textures gets none. Files are read and
written in bands in the characters' own format and bit depth, each UDIM tile on
its own. A map is composed at most ``MAX_RESOLUTION`` (and ``--texture-resolution``) on
a side, known from the files' headers before any work (``plan_maps``). A float map's
texels are checked as they are read: a NaN or inf is refused, or (``non_finite="skip"``)
its character is left out of that map.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, MutableMapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..errors import InputError, OutputError

if TYPE_CHECKING:  # (OpenImageIO, which images.maps imports, loads only when textures are composed)
    from .maps import UVLayout

#: The UsdPreviewSurface inputs composed, and how their values blend (``images.skin.MAP_KINDS``).
MAP_KINDS = {"diffuseColor": "colour", "normal": "normal", "roughness": "scalar"}
#: Texture files written per map: <mesh>_<map>[.<UDIM>].<extension of the first character's file>;
#: <mesh> is the mesh's path with "/" as "_" (``outputs.file_stems``: made unique).
MAP_NAMES = {"diffuseColor": "diffuse", "normal": "normal", "roughness": "roughness"}
#: Bytes per texel of a band: per character of the weights' kept levels (float32, 4/3 of the
#: raster's texels, the next band's made beside this one's; a map larger than the raster keeps
#: them ``weight_factor``^2 times fewer), and per channel of the widest map for each of its
#: characters in flight (threads + 1: its rows, their pyramid and the sums'): what
#: ``texture_cost`` counts (decision 018 has the calibration).
WEIGHT_BYTES = 11.0
MAP_BYTES = 16.0
#: Bytes per texel and channel of a resampled file's chunk in flight (its rows as stored and as
#: float32): what ``texture_cost`` counts beside ``RESAMPLE_ROWS``.
RESAMPLE_BYTES = 6.0
#: The largest side of a composed map (a larger one is composed at this size, its aspect kept). The
#: blend's coarsest band is 1/64 of the map's side and each band of ``skin.BAND_TEXELS`` needs 4 of
#: them as margin either side: at 16384 a side the bands are 256 rows with 1024 rows of margin each
#: way (every texel blended 9 times, the readers keeping 2,300 rows), and one 16384^2 map had not
#: composed a tenth of itself in minutes (decision 020). 8192 (8K) is the largest map a face wears in film pipelines: there the
#: margin is 2x a band's rows, as at 4096.
MAX_RESOLUTION = 8192
#: What a float map with NaN or inf texels does (``compose_textures``'s ``non_finite``).
NON_FINITE_MODES = ("refuse", "skip")


class MapFile(Protocol):
    """A character's map as its UsdUVTexture reads it (``stage.materials.TextureMap`` is one): its
    UsdPreviewSurface input, its file (with <UDIM> for tiles), the UDIM tiles found (() for a
    single file), the output connected, the primvar its st reads, the scale and bias it is
    decoded with, its colour space and its shader's prim (for messages)."""

    @property
    def input(self) -> str: ...
    @property
    def file(self) -> str: ...
    @property
    def tiles(self) -> tuple[int, ...]: ...
    @property
    def output(self) -> str: ...
    @property
    def varname(self) -> str: ...
    @property
    def scale(self) -> tuple[float, ...] | None: ...
    @property
    def bias(self) -> tuple[float, ...] | None: ...
    @property
    def colour_space(self) -> str: ...
    @property
    def where(self) -> str: ...
    def tile_files(self) -> Mapping[int, str]:
        """{tile: file} (1001 for a single file)."""
        ...


@dataclass
class MeshMaps:
    """The maps of one mesh: for each UsdPreviewSurface input, (character index, its map) of the
    characters that have it; the UV layout of the UVs those maps read."""

    mesh: int  # index into the job's meshes
    rel_path: str
    layout: UVLayout | None  # (None until the stage layer has found one)
    maps: MutableMapping[str, list[tuple[int, MapFile]]] = field(default_factory=dict)  # input -> [(character, its map)]
    names: list[str] = field(default_factory=list)  # the characters' names, for messages
    sizes: MutableMapping[str, MutableMapping[int, tuple[int, int]]] = field(
        default_factory=dict
    )  # input -> {tile: (w, h) composed}: plan_maps

    def tiles(self) -> list[int]:
        """Every UDIM tile any character's maps have (1001 for single files)."""
        return sorted({t for srcs in self.maps.values() for _, tex in srcs for t in (tex.tiles or (1001,))})

    def name(self, k: int) -> str:
        return self.names[k] if k < len(self.names) else f"character {k}"


def composed_size(sizes: list[tuple[int, int]], resolution: int = 0) -> tuple[int, int]:
    """(width, height) a map is composed at from its characters' (width, height) for one tile: the
    largest of them, scaled down (aspect kept) when its larger side is above ``resolution`` (the
    job's ``--texture-resolution``; 0: none) or ``MAX_RESOLUTION``; never scaled up."""
    w, h = max(sizes, key=lambda wh: wh[0] * wh[1])
    cap = min(resolution, MAX_RESOLUTION) if resolution else MAX_RESOLUTION
    if max(w, h) <= cap:
        return w, h
    s = cap / max(w, h)
    return max(1, round(w * s)), max(1, round(h * s))


def plan_maps(meshes: list[MeshMaps], headers: Callable[[str], tuple[int, int, int]], resolution: int = 0) -> list[str]:
    """Each map's size for each UDIM tile (``MeshMaps.sizes``, ``composed_size``), from the files'
    headers alone, before any work; returns the notes: a map larger than ``MAX_RESOLUTION``,
    maps of different sizes, UDIM tiles some characters lack (those tiles come from the others)."""
    notes = []
    for mm in meshes:
        tiles = mm.tiles()
        for inp, srcs in mm.maps.items():
            mm.sizes[inp] = {}
            lacking: dict[int, list[int]] = {}
            smaller, differ = None, None
            for tile in tiles:
                files = {k: tex.tile_files().get(tile) for k, tex in srcs}
                sized = {k: headers(f)[:2] for k, f in files.items() if f is not None}
                have = list(sized.values())
                for k, f in files.items():
                    if f is None:
                        lacking.setdefault(k, []).append(tile)
                if not have:
                    continue
                size = mm.sizes[inp][tile] = composed_size(have, resolution)
                big = max(have, key=lambda wh: wh[0] * wh[1])
                if size != big and smaller is None:
                    smaller = (big, size, [k for k, wh in sized.items() if wh == big], tile if len(tiles) > 1 else None)
                elif size == big and len(set(have)) > 1 and differ is None:
                    differ = size
            at = f"{mm.rel_path} {inp}"
            if smaller is not None and not (resolution and resolution < MAX_RESOLUTION):  # (one asked for is no news)
                (bw, bh), (w, h), whose, in_tile = smaller
                each = [f"{mm.name(k)}'s" for k in whose]
                owners = each[0] if len(each) == 1 else f"{', '.join(each[:-1])} and {each[-1]}"
                maps = f"{owners} map{'s' if len(whose) > 1 else ''}{f' (tile {in_tile})' if in_tile else ''} {'are' if len(whose) > 1 else 'is'}"
                notes.append(f"{at}: {maps} {bw}x{bh}; composed at {w}x{h}, the largest blendsynth composes")
            if differ is not None:
                notes.append(f"{at}: the characters' maps differ in size; composed at {differ[0]}x{differ[1]}")
            if lacking:
                who = "; ".join(f"{mm.name(k)} lacks {', '.join(map(str, t))}" for k, t in sorted(lacking.items()))
                notes.append(f"{at}: UDIM tiles missing for some characters ({who}); those tiles are composed from the others")
    return notes


@dataclass
class WrittenMap:
    """A composed map: its file name (with <UDIM> for tiles) in the textures folder, and the first
    character's map it follows (output, scale, bias, colour space, primvar)."""

    input: str
    file: str
    like: MapFile


#: Rows of a file read at a time when it is resampled to the size composed: a band of the composed
#: map can span the whole of a much larger file (one 16384^2 map capped at 1024 was read whole,
#: 3.2 GB of float rows, in the newcomer's review of issue 37); in chunks of this many of the
#: file's rows a reader holds RESAMPLE_ROWS x its width at a time, whatever the ratio.
RESAMPLE_ROWS = 256


def reader_keep(file_size: tuple[int, int], size: tuple[int, int]) -> int:
    """Rows an ``ImageRows`` of a (width, height) file composed at ``size`` keeps between bands: the
    composed map's bands' overlap (``skin.kept_rows`` of its size) in the file's rows, with the
    resampler's row either side."""
    from . import skin

    (fw, fh), (w, h) = file_size, size
    if (fw, fh) == (w, h):
        return skin.kept_rows(h, w)
    if h <= skin.rows_per_band(w, skin.levels_for(h, w)):  # one band: only the chunks' shared rows
        return 2
    return int(np.ceil(skin.kept_rows(h, w) * fh / h)) + 2


def _resampled(reader, width: int, height: int):
    """rows(y0, y1) of ``reader`` (an ImageRows) at width x height, bilinear (texel centres), the
    file's rows read RESAMPLE_ROWS at a time (each output row is computed alone: the same values
    in any chunking)."""
    if (reader.width, reader.height) == (width, height):
        return reader.rows
    sy, sx = reader.height / height, reader.width / width
    xs = np.clip((np.arange(width) + 0.5) * sx - 0.5, 0, reader.width - 1)
    x0 = np.floor(xs).astype(np.int64)
    x1 = np.minimum(x0 + 1, reader.width - 1)
    fx = (xs - x0).astype(np.float32)[None, :, None]
    step = max(1, int(RESAMPLE_ROWS // max(1.0, sy)))  # output rows a chunk: at most RESAMPLE_ROWS + 2 of the file's

    def chunk(y0: int, y1: int) -> np.ndarray:
        ys = np.clip((np.arange(y0, y1) + 0.5) * sy - 0.5, 0, reader.height - 1)
        r0 = np.floor(ys).astype(np.int64)
        r1 = np.minimum(r0 + 1, reader.height - 1)
        lo, hi = int(r0.min()), int(r1.max()) + 1
        block = reader.rows(lo, hi)
        fy = (ys - r0).astype(np.float32)[:, None, None]
        a = block[r0 - lo] * (1 - fy) + block[r1 - lo] * fy
        return a[:, x0] * (1 - fx) + a[:, x1] * fx

    def rows(y0: int, y1: int) -> np.ndarray:
        if y1 - y0 <= step:
            return chunk(y0, y1)
        out = np.empty((y1 - y0, width, reader.channels), np.float32)
        for a in range(y0, y1, step):
            b = min(y1, a + step)
            out[a - y0 : b - y0] = chunk(a, b)
        return out

    return rows


def _as_unit(rows, tex, channels: int):
    """rows in [0, 1]: a normal map decoded by its texture's scale and bias (default 2, -1 for
    integer files) and encoded back as (n + 1) / 2; the channel count made ``channels``."""
    scale, bias = _normal_coding(tex)

    def read(y0: int, y1: int) -> np.ndarray:
        px = rows(y0, y1)
        if px.shape[2] != channels:
            px = (
                px[..., :channels]
                if px.shape[2] > channels
                else np.concatenate([px, np.repeat(px[..., -1:], channels - px.shape[2], axis=2)], axis=2)
            )
        if scale is not None:
            px = px.copy()
            px[..., :3] = (px[..., :3] * scale + bias + 1.0) * 0.5
        return px

    return read


def _normal_coding(tex):
    """(scale, bias) of the first three channels of a normal map, or (None, None) for other maps
    and for the coding n = 2 value - 1 (the default of integer files), whose values are already
    what the blend takes: nothing to convert."""
    if tex.input != "normal":
        return None, None
    scale = np.array(tex.scale[:3] if tex.scale else (2.0, 2.0, 2.0), np.float32)
    bias = np.array(tex.bias[:3] if tex.bias else (-1.0, -1.0, -1.0), np.float32)
    if np.all(scale == 2.0) and np.all(bias == -1.0):
        return None, None
    return scale, bias


def _encoded(write, tex):
    """write(y0, y1, px) of unit-coded normals back in the first character's coding."""
    scale, bias = _normal_coding(tex)
    if scale is None:
        return write
    safe = np.where(np.abs(scale) > 1e-12, scale, 1.0)

    def out(y0: int, y1: int, px: np.ndarray) -> None:
        px = px.copy()
        px[..., :3] = ((px[..., :3] * 2.0 - 1.0) - bias) / safe
        write(y0, y1, px)

    return out


def compose_textures(
    meshes: list[MeshMaps],
    weights: np.ndarray,
    starts: np.ndarray,
    folder: str,
    resolution: int = 0,
    progress: Callable[[str, float], None] = lambda stage, fraction: None,
    threads: int = 1,
    non_finite: str = "refuse",
) -> tuple[Mapping[int, list[WrittenMap]], list[str], list[str]]:
    """Compose every map of ``meshes`` into ``folder`` (which exists); returns ({mesh: its written
    maps}, notes, warnings). ``weights`` (n, K) the composition's per vertex, ``starts`` each mesh's
    first point; ``threads`` how many of a band's maps are blended at once (the same files for any);
    ``resolution`` the largest side of a map (``composed_size``; 0: each map at its characters'
    largest, up to ``MAX_RESOLUTION``); ``non_finite``: a float map with a NaN or inf texel is
    refused (InputError naming the file and its character) or, "skip", its character is left out
    of that map (a warning; float maps are then read once more before the blend)."""
    from . import oiio, skin  # (OpenImageIO loads only when textures are composed)

    if non_finite not in NON_FINITE_MODES:
        raise ValueError(f"non_finite must be one of {', '.join(NON_FINITE_MODES)}, got {non_finite!r}")
    written: dict[int, list[WrittenMap]] = {}
    warnings: list[str] = []
    # progress: in maps of a tile; a group's maps are blended together, so its fraction counts them all
    total = sum(len(m.maps) * len(m.tiles()) for m in meshes) or 1
    done = 0
    from ..outputs import file_stems

    for mm, stem in zip(meshes, file_stems([mm.rel_path for mm in meshes])):
        layout = mm.layout
        if layout is None:
            raise ValueError(f"{mm.rel_path}: its maps have no UV layout to be composed through")
        point_w = weights[starts[mm.mesh] + layout.vertex]
        out_maps = _written_maps(mm, stem)
        for tile in mm.tiles():
            offset = ((tile - 1001) % 10, (tile - 1001) // 10)
            opened: list = []
            try:
                groups = _tile_jobs(mm, out_maps, tile, folder, resolution, non_finite, opened, warnings)
                for (w, h), jobs in groups.items():
                    tw = skin.TexelWeights(layout.uv, layout.tris, point_w, offset)
                    at = f"textures: {stem}"
                    try:
                        skin.blend_in_bands(
                            jobs,
                            tw,
                            w,
                            h,
                            threads=threads,
                            progress=_group_progress(progress, at, done, len(jobs), total),
                        )
                    except oiio.NonFiniteTexels as e:
                        raise _refused(mm, e) from None
                    except oiio.RowsUnreadable as e:  # (a PNG's damage is known before work: materials._unusable)
                        raise _unreadable(mm, e) from None
                    done += len(jobs)
            finally:
                for o in opened:
                    o.close()
            done += len(mm.maps) - sum(len(jobs) for jobs in groups.values())  # (maps no character has in this tile)
        written[mm.mesh] = out_maps
    return written, [], warnings


def _group_progress(progress: Callable[[str, float], None], at: str, done: int, n: int, total: int) -> Callable[[float], None]:
    """A group of ``n`` maps' fraction done as the job's (``done`` of ``total`` maps before it)."""
    return lambda f: progress(at, (done + n * f) / total)


def _character_rows(reads: list[Callable[[int, int], np.ndarray]]) -> Callable[[int, int, int], np.ndarray]:
    """read(k, y0, y1): rows y0..y1 of the k-th character's map (``skin.MapJob.read``)."""
    return lambda k, y0, y1: reads[k](y0, y1)


def _who(mm: MeshMaps, path: str) -> tuple[str, str]:
    """(character name, map) whose file ``path`` is."""
    for inp, srcs in mm.maps.items():
        for k, tex in srcs:
            if path in tex.tile_files().values():
                return mm.name(k), inp
    return "a character", "a"


def _written_maps(mm: MeshMaps, stem: str) -> list[WrittenMap]:
    """The maps of ``mm`` to write: <stem>_<map>[.<UDIM>].<the first character's extension>."""
    udim = any(tex.tiles for srcs in mm.maps.values() for _, tex in srcs)
    out_maps = []
    for inp, srcs in mm.maps.items():
        ext = os.path.splitext(srcs[0][1].file)[1].lower() or ".png"
        out_maps.append(WrittenMap(input=inp, file=f"{stem}_{MAP_NAMES[inp]}{'.<UDIM>' if udim else ''}{ext}", like=srcs[0][1]))
    return out_maps


def _unreadable(mm: MeshMaps, e) -> InputError:
    """The error for a character's file whose rows ``e`` (``oiio.RowsUnreadable``) cannot be read."""
    name, inp = _who(mm, e.path)
    return InputError(
        f"{e.path}: {name}'s {inp} map cannot be read (rows {e.y0}-{e.y1}: {e.reason}); "
        f"fix the file, or remove it to leave {name} out of that map"
    )


def _refused(mm: MeshMaps, e) -> InputError:
    from . import oiio

    name, inp = _who(mm, e.path)
    return InputError(
        f"{e.path}: {name}'s {inp} map has texels that are {oiio.NOT_FINITE} (the first at x={e.x}, y={e.y}); "
        f"fix the file, or pass --non-finite-texels skip to leave {name} out of that map"
    )


def _finite_write(writer, mm: MeshMaps, inp: str, file: str, have: list[int]):
    """``writer.write``, its ``NonFiniteBand`` (a band the blend made NaN or inf) said as the map
    and the characters it was blended from: the job fails and nothing is committed."""
    from . import oiio

    def write(y0: int, y1: int, px: np.ndarray) -> None:
        try:
            writer.write(y0, y1, px)
        except oiio.NonFiniteBand as e:
            raise OutputError(
                f"{file}: {mm.rel_path}'s composed {inp} map came out not finite (NaN or inf, rows {e.y0}-{e.y1}) from "
                f"{', '.join(mm.name(k) for k in have)}'s maps; nothing is written: check those files' texels"
            ) from None

    return write


def _tile_jobs(
    mm: MeshMaps, out_maps: list[WrittenMap], tile: int, folder: str, resolution: int, non_finite: str, opened: list, warnings: list
):
    """{(width, height): [skin.MapJob]} of one UDIM tile's maps, their readers and writers added to
    ``opened``; with ``non_finite`` "skip", a character whose float map is not finite left out (a warning)."""
    from . import oiio, skin

    groups: dict[tuple[int, int], list] = {}
    for wm, (inp, srcs) in zip(out_maps, mm.maps.items()):
        have = [(k, tex, f) for k, tex in srcs if (f := tex.tile_files().get(tile)) is not None]
        if non_finite == "skip":
            kept = []
            for k, tex, f in have:
                bad = oiio.first_non_finite(f)
                if bad is None:
                    kept.append((k, tex, f))
                else:
                    warnings.append(
                        f"{f}: {mm.name(k)}'s {inp} map has texels that are {oiio.NOT_FINITE} (the first at x={bad.x}, "
                        f"y={bad.y}); {mm.name(k)} is left out of that map"
                    )
            if have and not kept:
                raise InputError(
                    f"{mm.rel_path} {inp}: every character's map of tile {tile} has texels that are {oiio.NOT_FINITE}; fix the files"
                )
            have = kept
        if not have:
            continue
        readers = [oiio.ImageRows(f, finite=True) for _, _, f in have]
        opened += readers
        size = composed_size([(r.width, r.height) for r in readers], resolution)
        for r in readers:  # (known once the file is open)
            r.keep = reader_keep((r.width, r.height), size)
        first = readers[0]
        channels = first.channels
        writer = oiio.RowWriter(
            os.path.join(folder, wm.file.replace("<UDIM>", str(tile))), size[0], size[1], channels, first.format, first.channel_names
        )
        opened.append(writer)
        reads = [_as_unit(_resampled(r, *size), tex, channels) for r, (_, tex, _) in zip(readers, have)]
        job = skin.MapJob(
            kind=MAP_KINDS[inp],
            read=_character_rows(reads),
            write=_encoded(_finite_write(writer, mm, inp, wm.file, [k for k, _, _ in have]), wm.like),
            have=[k for k, _, _ in have],
            fresh=True,  # (every read converts the file's rows into a new array)
        )
        groups.setdefault(size, []).append(job)
    return groups


@dataclass(frozen=True)
class TextureCost:
    """What composing a job's textures costs, from the files' headers (``texture_cost``): ``peak``
    bytes; ``read`` texels of every character's file as stored (decoding them: the most of the
    time, decision 019); ``blend`` texel-character-maps at the sizes composed (the pyramids,
    writing)."""

    peak: float = 0.0
    read: float = 0.0
    blend: float = 0.0
    maps: int = 0  # map files written (a UDIM map: one a tile)
    resampled: float = 0.0  # texels composed from a file of another size (bilinear, in numpy)


def texture_cost(
    meshes: list[MeshMaps], headers: Callable[[str], tuple[int, int, int]], n_characters: int, resolution: int = 0, threads: int = 1
) -> TextureCost:
    """``TextureCost`` of composing the textures, from the files' headers: the peak is one band of
    the largest map (its weights' kept levels, and for each character in flight its rows, their
    pyramid and the sums') plus the rows every reader keeps between bands (``reader_keep``) and,
    where a file is resampled, the chunk of its rows in flight (``RESAMPLE_ROWS``); the work is
    every file's texels as stored (read) and as composed (blended). The bands and chunks bound
    the memory, not the maps' size."""
    from . import skin

    band_peak, kept, chunks, read, blend, files, resampled_texels = 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0
    for mm in meshes:
        for srcs in mm.maps.values():
            sizes = []
            for _, tex in srcs:
                for f in tex.tile_files().values():
                    try:
                        sizes.append(headers(f))
                    except InputError:
                        continue
            if not sizes:
                continue
            c = max(sizes, key=lambda s: s[0] * s[1])[2]
            w, h = composed_size([(w, h) for w, h, _ in sizes], resolution)  # (capped, never scaled up, as composed)
            kept += sum(reader_keep((fw, fh), (w, h)) * fw * fc * 2.0 for fw, fh, fc in sizes)  # (8- or 16-bit rows, mostly)
            resampled = [fw * fc for fw, fh, fc in sizes if (fw, fh) != (w, h)]
            if resampled:  # a chunk's rows as float32, twice (the rows and their vertical blend), per reader in flight
                chunks = max(chunks, RESAMPLE_BYTES * (RESAMPLE_ROWS + 2) * max(resampled) * (max(1, threads) + 1))
            lv = skin.levels_for(h, w)
            texels = min(h, skin.rows_per_band(w, lv) + 2 * skin.margin(lv)) * w
            per_texel = WEIGHT_BYTES * n_characters / skin.weight_factor(h, w, lv) ** 2 + MAP_BYTES * c * (max(1, threads) + 1)
            band_peak = max(band_peak, texels * per_texel)
            read += float(sum(fw * fh for fw, fh, _ in sizes))  # every character's file (each UDIM tile) as stored
            blend += float(w * h) * len(sizes)  # ... at the size composed
            files += len({t for _, tex in srcs for t in tex.tile_files()})
            resampled_texels += float(w * h) * len(resampled)
    return TextureCost(band_peak + kept + chunks, read, blend, files, resampled_texels)
