"""A folder of USD characters as a training library (a host's "training folder": Blender's panel).

Every USD file directly in the folder is a training character, except the files blendsynth
itself writes beside a job, which are skipped by the marks they carry (not by their names):

- recipe stages (``--save-recipe``, Publish's ``NAME.recipe.usda``): a prim with
  BlendsynthRecipeAPI;
- overlays (``--overlay``): only ``over``s, with blendsynth's provenance (``write.is_our_overlay``);
- sculpt stages a host wrote for a job (Publish's ``NAME.sculpt.usdc``): ``tokens.SCULPT_MARK``
  in their layer's customLayerData (``arrays.write_character(sculpt=True)``);
- the assets it wrote (``synth``'s output, Publish's ``NAME.usdc``): blendsynth's provenance in
  their layer's customLayerData (a character made by the library must not train it).

Any other file must be a character (a Mesh with expressions); one that is not is refused in
one line naming it, so a stray prop, a hand-exported sculpt or an older side file never
trains the library.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from pxr import Usd, UsdGeom

from ..errors import InputError
from . import tokens
from .files import composition_errors, open_stage
from .read import CharacterSource
from .recipe import find_recipes
from .refs import StageRef
from .units import Units
from .write import is_our_overlay

#: the file names a training folder's characters may have
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")


@dataclass(frozen=True, kw_only=True)
class LibraryCharacter:
    """One training character of a folder: its file, its units and its meshes' paths under its root."""

    path: str
    units: Units
    mesh_paths: tuple[str, ...]


def written_by_blendsynth(path: str, stage: Usd.Stage) -> str | None:
    """What blendsynth file ``path`` (opened as ``stage``) is by its marks ("a recipe", "an
    overlay", "a sculpt", "an asset"), or None when it carries none."""
    if is_our_overlay(path):
        return "an overlay"
    data = stage.GetRootLayer().customLayerData
    if data.get(tokens.SCULPT_MARK):
        return "a sculpt"
    if find_recipes(stage):
        return "a recipe"
    if tokens.PROVENANCE_KEY in data:
        return "an asset"
    return None


def folder_characters(folder: str) -> list[LibraryCharacter]:
    """The training characters of ``folder`` (its USD files, sorted; blendsynth's own skipped);
    an InputError for a folder with none, or a file that is no character."""
    names = sorted(f for f in os.listdir(folder) if f.lower().endswith(USD_SUFFIXES) and not f.startswith("."))
    found = []
    for name in names:
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            continue
        stage = open_stage(path)
        if written_by_blendsynth(path, stage) is not None:
            continue
        found.append(_character(path, stage, folder))
    if not found:
        raise InputError(f"{folder}: no USD character in the training folder (blendsynth's own recipes, sculpts and assets are skipped)")
    return found


def _character(path: str, stage: Usd.Stage, folder: str) -> LibraryCharacter:
    """The character file ``path`` is, or one InputError line naming it."""
    src = CharacterSource(StageRef.parse(path), Usd.TimeCode.Default(), "character", stage=stage)
    has_mesh = any(p.IsA(UsdGeom.Mesh) for p in Usd.PrimRange(src.root))
    if has_mesh:
        src.find_meshes()
    if not has_mesh:
        broken = composition_errors(stage, src.root.GetPath())
        if broken:
            raise InputError(
                f"{path}: not a training character, its composition is broken ({broken[0].rstrip('.')}); "
                f"fix the file or move it out of the training folder {folder}"
            )
    if not has_mesh or not src.find_expressions():
        what = "no Mesh" if not has_mesh else "no expressions: no blend shapes, no Expressions scope"
        raise InputError(f"{path}: not a training character ({what}); move it out of the training folder {folder}")
    return LibraryCharacter(path=path, units=src.units, mesh_paths=tuple(m.rel_path for m in src.meshes))
