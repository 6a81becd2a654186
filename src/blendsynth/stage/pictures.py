"""Read what the pictures need from stages (the images package never sees pxr)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from pxr import Usd, UsdGeom

from ..errors import InputError, StageError
from ..images.maps import write_maps
from ..images.preview import PreviewData, write_previews
from ..images.raster import fan_triangles
from . import tokens
from .schema import has_api
from .load import concatenate_meshes
from .read import CharacterSource
from .refs import StageRef, find_recorded_input
from .shapes import ShapesByMesh
from .uv import uv_layout
from ..outputs import check_folder, ensure_folder, file_stems

if TYPE_CHECKING:  # the renderer is loaded only when a preview is drawn
    from ..images.render import Skin


class ResultView:
    """A result stage's meshes with their composition primvars."""

    def __init__(self, path: str):
        self.src = CharacterSource(StageRef.parse(path), Usd.TimeCode.Default(), "result")
        self.src.find_meshes()
        self.path = path
        self.meshes = []
        for ms in self.src.meshes:
            prim = self.src.stage.GetPrimAtPath(ms.prim_path)
            if not has_api(prim, tokens.RESULT_API):
                raise StageError(
                    f"{self.src.where(ms.prim_path)}: not a blendsynth result (no BlendsynthResultAPI); run blendsynth synth first"
                )
            from .checks import check_result  # one set of rules with `blendsynth validate`

            problems = [f for f in check_result(prim, ms.topology.n_points, self.src.ref.file) if f.is_error]
            if problems:
                raise StageError(
                    f"{problems[0].where}: {problems[0].message}: not a usable blendsynth result "
                    "(`blendsynth validate` lists every problem); re-run synth for it"
                )
            pvs = UsdGeom.PrimvarsAPI(prim)
            chars = list(prim.GetAttribute(tokens.CHARACTERS_ATTR).Get())
            n = ms.topology.n_points
            w = np.asarray(pvs.GetPrimvar(tokens.WEIGHTS_PRIMVAR).Get(), dtype=np.float64).reshape(n, len(chars))
            r = np.asarray(pvs.GetPrimvar(tokens.RESIDUAL_PRIMVAR).Get(), dtype=np.float64)
            self.meshes.append((ms, prim, chars, w, r))

    def labels(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Mesh ``i``'s per-vertex labels and its label table (rows: the characters of each set)."""
        ms, prim = self.meshes[i][:2]
        n = ms.topology.n_points
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(tokens.LABEL_PRIMVAR)
        lab = np.asarray(pv.Get(), dtype=np.int64) if pv else np.zeros(0, dtype=np.int64)
        if lab.shape != (n,):
            raise StageError(f"{self.src.where(ms.prim_path)}: {tokens.LABEL_PRIMVAR} has {lab.size} values, expected {n}")
        size = int(prim.GetAttribute(tokens.SET_SIZE_ATTR).Get() or 1)
        return lab, np.asarray(prim.GetAttribute(tokens.LABEL_SETS_ATTR).Get(), dtype=np.int64).reshape(-1, size)


def bake_stage(path: str, out_dir: str, resolution: int = 1024) -> list[str]:
    """UV maps of every result mesh; nothing is written unless every mesh has UVs."""
    view = ResultView(path)
    check_folder(out_dir, "--out")
    layouts = [uv_layout(prim, ms.topology, view.src.where(ms.prim_path)) for ms, prim, *_ in view.meshes]
    ensure_folder(out_dir, "--out")
    files = []
    stems = file_stems([ms.rel_path for ms, *_ in view.meshes])
    for (_ms, _prim, chars, w, r), layout, stem in zip(view.meshes, layouts, stems):
        files += write_maps(out_dir, stem, layout, w, r, chars, resolution)
    return files


def preview_stage(
    path: str, out_dir: str, size: int = 256, compare: bool = True, textures_at: str | None = None, anchor: str | None = None
) -> tuple[list[str], list[str]]:
    """Preview sheets of a result stage (its sculpt and training characters found
    through the provenance it records) or of any character stage. While a result is being
    written: ``anchor``, where it will be (its provenance's paths are relative to that), and
    ``textures_at``, where its own texture files are until they are in place."""
    check_folder(out_dir, "--out")
    src = CharacterSource(StageRef.parse(path), Usd.TimeCode.Default(), "character")
    src.find_meshes()
    notes: list[str] = []
    topo, starts = concatenate_meshes(src.meshes)
    corner_tris, _ = fan_triangles(topo.face_counts)
    tris = topo.face_indices[corner_tris]
    neutral = np.concatenate([m.points for m in src.meshes])
    data = PreviewData(topo, tris, neutral, up_axis=src.up_axis)
    skin = diffuse_skin(src, notes, textures_at)
    if skin is not None:
        data.skins["synthesized"] = skin
    for name, per_mesh in src.find_expressions().items():
        data.expressions[name] = _offsets(src, starts, name, per_mesh)
    prims = [src.stage.GetPrimAtPath(m.prim_path) for m in src.meshes]
    if all(has_api(p, tokens.RESULT_API) for p in prims):
        view = ResultView(path)
        data.characters = view.meshes[0][2]
        data.weights = np.concatenate([m[3] for m in view.meshes])
        data.residual = np.concatenate([m[4] for m in view.meshes])
        prov = src.stage.GetRootLayer().customLayerData.get(tokens.PROVENANCE_KEY, {})
        inputs = prov.get("inputs", {})
        at = anchor or path  # the provenance's paths are relative to where the result is meant to be
        data.sculpt = _load_shape(inputs.get("target"), at, "sculpt", len(neutral), notes)
        nearest = data.characters[int(np.argmax(data.weights.mean(axis=0)))] if data.characters else None
        for text in list(inputs.get("training", [])):
            char = _open_character(text, at, notes)
            if char is None:
                continue
            pts = np.concatenate([m.points for m in char.meshes])
            if len(pts) != len(neutral):
                notes.append(f"{text}: not the result's topology; left out of the previews")
                continue
            data.training[char.name] = pts
            skin = diffuse_skin(char, notes)
            if skin is not None:
                data.skins[char.name] = skin
            if compare and char.name == nearest:
                data.compare_name = char.name
                for name, per_mesh in char.find_expressions().items():
                    if name in data.expressions:
                        data.compare[name] = pts + _offsets(char, starts, name, per_mesh)
    ensure_folder(out_dir, "--out")
    files, more = write_previews(data, out_dir, size)
    return files, notes + more


def pictures_read_files(path: str) -> Mapping[str, str]:
    """{real path: what it is} of every file ``preview`` or ``bake`` of the stage at ``path`` reads:
    its layers and textures, and, for a result, the sculpt's and training characters' stages,
    layers and textures found through its provenance (the contact sheet's). None may be written
    over (``cli._into_folder``'s OutputSet protects them all, as synth protects its inputs)."""
    from pxr import Sdf

    from .write import stage_files

    file = StageRef.parse(path).file
    files = {os.path.realpath(file): "the stage read"}
    files.update(stage_files(file))
    try:
        layer = Sdf.Layer.FindOrOpen(file)
    except Exception:  # (unreadable: the command itself says why)
        layer = None
    inputs = (layer.customLayerData.get(tokens.PROVENANCE_KEY, {}) if layer is not None else {}).get("inputs", {})
    recorded = [inputs.get("target")] + list(inputs.get("training", []) or [])
    for text in recorded:
        found = find_recorded_input(text, path) if isinstance(text, str) and text else None
        if found is None:
            continue
        char = StageRef.parse(found).file
        for real, what in stage_files(char).items():
            files.setdefault(real, f"{what} (of {text}, read through the result's provenance)")
        files.setdefault(os.path.realpath(char), f"an input stage ({text}, read through the result's provenance)")
    return files


def _offsets(src: CharacterSource, starts: np.ndarray, name: str, per_mesh: ShapesByMesh) -> np.ndarray:
    """(N, 3) one expression's offsets over all of a character's meshes (zero where absent)."""
    return src.joined_shape(starts, name, per_mesh)[0]


def _open_character(text, result_path, notes):
    found = find_recorded_input(text, result_path) if text else None
    if found is None:
        notes.append(f"{text}: not found (relative to here or to the result); left out of the previews")
        return None
    try:
        char = CharacterSource(StageRef.parse(found), Usd.TimeCode.Default(), "character")
        char.find_meshes()
        return char
    except (StageError, InputError) as e:
        notes.append(f"{text}: {e}; left out of the previews")
        return None


def _load_shape(text, result_path, what, n, notes):
    char = _open_character(text, result_path, notes) if text else None
    if char is None:
        return None
    pts = np.concatenate([m.points for m in char.meshes])
    if len(pts) != n:
        notes.append(f"{text}: the {what} does not have the result's {n} points; left out")
        return None
    return pts


#: Diffuse textures are shown at most this many texels on a side (a preview cell is smaller).
PREVIEW_TEXTURE = 1024


def diffuse_skin(src: CharacterSource, notes: list[str], folder: str | None = None) -> Skin | None:
    """The character's diffuse textures as a ``render.Skin`` for the previews, or None: each mesh's
    bound UsdPreviewSurface diffuse texture (a UDIM set shows its tile 1001), read at most
    PREVIEW_TEXTURE texels on a side."""
    from ..images import oiio
    from ..images.render import Skin
    from .materials import mesh_maps

    corner: list[np.ndarray] = []
    which: list[np.ndarray] = []
    images: list[np.ndarray] = []
    any_skin = False
    for ms in src.meshes:
        prim = src.stage.GetPrimAtPath(ms.prim_path)
        corner_tris, _ = fan_triangles(ms.topology.face_counts)
        n_tris = len(corner_tris)
        tex = mesh_maps(prim, []).get("diffuseColor")
        layout = None
        if tex is not None:
            try:
                layout = uv_layout(prim, ms.topology, src.where(ms.prim_path), tex.varname)
                file = tex.tile_files()[min(tex.tile_files())]
                if folder and not os.path.exists(file):
                    file = os.path.join(folder, os.path.basename(file))
                px, _ = oiio.read_image(file)
                if not np.isfinite(px).all():  # (a float file's NaN would spread through the shading)
                    raise InputError(f"{file} has texels that are not finite (NaN or inf)")
            except (StageError, InputError, KeyError) as e:
                notes.append(f"{src.where(ms.prim_path)}: its diffuse texture is not shown ({e})")
                layout = None
        if layout is None or tex is None:  # (a layout only with a texture)
            corner.append(np.zeros((n_tris, 3, 2)))
            which.append(np.full(n_tris, -1))
            continue
        step = max(1, -(-max(px.shape[:2]) // PREVIEW_TEXTURE))
        px = px[::step, ::step]
        if px.shape[2] < 3:
            px = np.repeat(px[..., :1], 3, axis=2)
        tile = (min(tex.tile_files()) - 1001) if tex.tiles else 0
        corner.append(layout.uv[layout.tris] - np.array([tile % 10, tile // 10]))
        which.append(np.full(n_tris, len(images)))
        images.append(px[..., :3])
        any_skin = True
    if not any_skin:
        return None
    return Skin(np.concatenate(corner), np.concatenate(which), tuple(images))
