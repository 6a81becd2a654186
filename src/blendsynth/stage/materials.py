"""The training characters' skin materials: UsdPreviewSurface and the textures it reads.

For each mesh of a character: the material bound to it (``UsdShade.MaterialBindingAPI``),
its surface's UsdPreviewSurface shader, and for each map blendsynth composes
(``MAPS``: diffuse colour, normal, roughness) the UsdUVTexture connected to it:
its ``file`` (resolved against the layer that authors it; ``<UDIM>`` tiles found
on disk), the output it feeds (``rgb``, ``r``, ...), the primvar its ``st`` reads,
and its scale, bias and colour space. Anything else (a value instead of a texture,
another shader, a MaterialX network) is not a map blendsynth composes: left out with
a note, never guessed.
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass

from pxr import Sdf, Usd, UsdShade

from ..images.textures import MAP_KINDS as MAPS  # the UsdPreviewSurface inputs composed
from ..images.textures import MapFile, MeshMaps
from .load import Inputs

UDIM_TOKEN = "<UDIM>"
_UDIM_TILE = re.compile(r"^1\d{3}$")


@dataclass(frozen=True, kw_only=True)
class TextureMap:
    """One map of one mesh of one character, as its UsdUVTexture reads it."""

    input: str  # the UsdPreviewSurface input: diffuseColor, normal, roughness
    file: str  # absolute path; with <UDIM> when the map is a set of tiles
    tiles: tuple[int, ...]  # UDIM tiles found (1001, ...); () for a single file
    output: str  # the UsdUVTexture output connected: rgb, r, g, b, a
    varname: str  # the primvar its st reads
    scale: tuple[float, ...] | None  # (4 floats: the input is a float4)
    bias: tuple[float, ...] | None
    colour_space: str  # sourceColorSpace: auto, sRGB, raw
    where: str  # the texture shader's prim, for messages

    def tile_files(self) -> Mapping[int, str]:
        """{tile: file} (1001 for a single file)."""
        if not self.tiles:
            return {1001: self.file}
        return {t: self.file.replace(UDIM_TOKEN, str(t)) for t in self.tiles}


def _resolved(attr: Usd.Attribute, value: Sdf.AssetPath) -> str:
    """The asset's absolute path: as Ar resolved it, else relative to the layer that authors it
    (a UDIM path, or a file that does not exist: reported by the caller)."""
    if value.resolvedPath and UDIM_TOKEN not in value.path:
        return value.resolvedPath
    path = value.path
    for spec in attr.GetPropertyStack(Usd.TimeCode.Default()):
        if spec.HasDefaultValue():
            return os.path.normpath(spec.layer.ComputeAbsolutePath(path)) if not os.path.isabs(path) else path
    return path


def _udim_tiles(path: str) -> tuple[int, ...]:
    if UDIM_TOKEN not in path:
        return ()
    head, tail = path.split(UDIM_TOKEN, 1)
    found = []
    for f in glob.glob(glob.escape(head) + "[0-9][0-9][0-9][0-9]" + glob.escape(tail)):
        tile = f[len(head) : len(f) - len(tail)]
        if _UDIM_TILE.match(tile):
            found.append(int(tile))
    return tuple(sorted(found))


def _connected(inp: UsdShade.Input):
    """(source shader, its output name) that ``inp`` reads, or None."""
    if not inp:
        return None
    sources, _ = inp.GetConnectedSources()
    if not sources:
        return None
    return UsdShade.Shader(sources[0].source.GetPrim()), str(sources[0].sourceName)


def _value(shader: UsdShade.Shader, name: str, default=None):
    inp = shader.GetInput(name)
    if not inp:
        return default
    v = inp.Get()
    return default if v is None else v


def mesh_maps(prim: Usd.Prim, notes: list[str]) -> Mapping[str, TextureMap]:
    """{UsdPreviewSurface input: its map} of the material bound to ``prim`` (a Mesh); {} without one."""
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not material:
        return {}
    surface, _, _ = material.ComputeSurfaceSource()
    if not surface or surface.GetIdAttr().Get() != "UsdPreviewSurface":
        notes.append(f"{prim.GetPath()}: its material {material.GetPath()} has no UsdPreviewSurface; its textures are not composed")
        return {}
    out = {}
    for name in MAPS:
        src = _connected(surface.GetInput(name))
        if src is None:
            continue
        tex, output = src
        if tex.GetIdAttr().Get() != "UsdUVTexture":
            notes.append(f"{tex.GetPath()}: {name} comes from a {tex.GetIdAttr().Get()} shader, not a UsdUVTexture; not composed")
            continue
        file_in = tex.GetInput("file")
        value = file_in.Get() if file_in else None
        if not value or not value.path:
            notes.append(f"{tex.GetPath()}: its inputs:file is empty; {name} is not composed")
            continue
        path = _resolved(file_in.GetAttr(), value)
        reader = _connected(tex.GetInput("st"))
        varname = "st"
        if reader is not None:
            v = _value(reader[0], "varname", "st")
            varname = str(v)
        scale, bias = _value(tex, "scale"), _value(tex, "bias")
        out[name] = TextureMap(
            input=name,
            file=path,
            tiles=_udim_tiles(path),
            output=output,
            varname=varname,
            scale=None if scale is None else tuple(float(x) for x in scale),
            bias=None if bias is None else tuple(float(x) for x in bias),
            colour_space=str(_value(tex, "sourceColorSpace", "auto")),
            where=str(tex.GetPath()),
        )
    return out


def _unusable(tex: TextureMap) -> str | None:
    """Why a texture cannot be composed (a file missing, unreadable or not an image; a PNG cut short or
    corrupt, ``oiio.png_damage``; no UDIM tile), or None."""
    from ..errors import InputError, file_kind
    from ..images.oiio import image_header, png_damage

    if UDIM_TOKEN in tex.file and not tex.tiles:
        return f"{tex.file} has no UDIM tiles on disk"
    for f in tex.tile_files().values():
        what = file_kind(f)  # (its type only: a FIFO or a device is never opened)
        if what is not None:
            return f"{f} is {what}, not a file"
        if not os.path.exists(f):
            return f"{f} does not exist"
        try:
            image_header(f)
            damage = png_damage(f)
        except InputError as e:
            return str(e).removeprefix(f"{f}: ") + f" ({f})"
        if damage:
            return f"{f} cannot be read ({damage})"
    return None


def character_textures(inputs: Inputs) -> tuple[list[MeshMaps], list[str], list[str]]:
    """The maps to compose for the job's meshes: ([textures.MeshMaps], notes, warnings).

    A mesh takes the maps any training character has for it; a character without one of
    them (or without a material) is left out of that map, with a note, and the map is
    composed from those that have it. A texture file that does not exist or cannot be read (a
    PNG cut short or corrupt: its chunks walked here, before any work) is a warning and leaves its
    character out of that map. The UVs are the ones the first character's maps
    read (its ``st`` primvar's name), from the sculpt where it has them.
    """
    from ..errors import StageError
    from .uv import uv_layout

    meshes: list[MeshMaps] = []
    notes: list[str] = []
    warnings: list[str] = []
    for i, ms in enumerate(inputs.training[0].meshes):
        per_char = []
        for c in inputs.training:
            prim = c.stage.GetPrimAtPath(c.meshes[i].prim_path)
            found = {}
            for name, tex in mesh_maps(prim, notes).items():
                problem = _unusable(tex)
                if problem:
                    warnings.append(f"{c.where(c.meshes[i].prim_path)}: the {name} texture {problem}; {c.name} is left out of that map")
                    continue
                found[name] = tex
            per_char.append(found)
        names = [n for n in MAPS if any(n in f for f in per_char)]
        if not names:
            continue
        mm = MeshMaps(i, ms.rel_path, None, names=[c.name for c in inputs.training])
        for n in names:
            found_maps: list[tuple[int, MapFile]] = [(k, f[n]) for k, f in enumerate(per_char) if n in f]
            mm.maps[n] = found_maps
            lacking = [c.name for c, f in zip(inputs.training, per_char) if n not in f]
            if lacking:
                notes.append(
                    f"{ms.rel_path}: {', '.join(lacking)} {'has' if len(lacking) == 1 else 'have'} no {n} texture; "
                    "it is composed from the others"
                )
        varname = mm.maps[names[0]][0][1].varname
        layout = None
        for src in (inputs.target, inputs.training[mm.maps[names[0]][0][0]]):
            try:
                layout = uv_layout(
                    src.stage.GetPrimAtPath(src.meshes[i].prim_path), src.meshes[i].topology, src.where(src.meshes[i].prim_path), varname
                )
                break
            except StageError:
                continue
        if layout is None:
            warnings.append(
                f"{ms.rel_path}: its textures read primvars:{varname}, which neither the sculpt nor the characters "
                "have as vertex or faceVarying UVs; its textures are not composed"
            )
            continue
        mm.layout = layout
        meshes.append(mm)
    return meshes, notes, warnings
