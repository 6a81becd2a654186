"""Read training characters and the target sculpt from USD stages.

A stage argument is ``file.usd`` (the stage's defaultPrim is the character)
or ``file.usd:/Prim/Path``. Under the character root every ``Mesh`` is part of
the character (matched across characters by its path relative to the root),
except those under the root's ``Expressions`` scope, which hold expressions
authored as plain Meshes.

Expressions are found two ways:
- UsdSkel: ``skel:blendShapes`` + ``skel:blendShapeTargets`` on the Mesh to
  ``BlendShape`` prims with dense or sparse (``pointIndices``) offsets and
  inbetweens (names and weights kept);
- plain Meshes: ``<root>/Expressions/<name>`` (a one-mesh character) or
  ``<root>/Expressions/<name>/<mesh path relative to the root>``, with the
  topology of the neutral mesh.

Points are taken into the character root's space (the mesh's local-to-root
transform is applied; offsets get its linear part) and into the target's units
and up axis when ``convert_units`` is set; otherwise a character whose
metersPerUnit or upAxis differ from the target's is refused.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
from pxr import Pcp, Sdf, Usd, UsdGeom

from ..errors import InputsChanged, StageError
from . import tokens
from .files import (
    composition_errors,
    file_signature,
    layer_signatures,
    open_stage,
    quiet_native_stderr,
)
from .meshes import MeshSource, read_mesh, read_template
from .refs import StageRef
from .shapes import Expressions, Offsets, ShapeSource, ShapesByMesh, find_expressions, read_shape
from .skin import SkinSource, read_skin
from .units import Units, prim_units, unit_conversion

#: what this module is: the character reader (opening stages is ``files``, arguments ``refs``, units
#: ``units``, meshes, skins and shapes their own modules, which the package imports from their homes)
__all__ = ["CharacterSource", "character_mesh_names"]


def character_mesh_names(text: str) -> list[str]:
    """The names of the Mesh prims of the character a stage argument names (its meshes' last path
    components, as the job matches a target's meshes to it by name), sorted; nothing else is read."""
    src = CharacterSource(StageRef.parse(text), Usd.TimeCode.Default(), "character")
    return sorted(prim.GetName() for prim in src.mesh_prims())


#: Opinions a recipe's own prim may add over the character it references without being
#: another character: how it is brought in and shown, and blendsynth's own attributes.
_INERT_INFO = frozenset(
    {
        "specifier",
        "typeName",
        "references",
        "payload",
        "apiSchemas",
        "kind",
        "active",
        "documentation",
        "customData",
        "variantSetNames",
        "variantSelection",
    }
)


def _only_inert_opinions(root: Usd.Prim, local: set[Sdf.Layer]) -> bool:
    """Whether the local layer stack's opinions on ``root`` and below change nothing of its geometry."""
    for prim in Usd.PrimRange(root):
        for spec in prim.GetPrimStack():
            if spec.layer not in local:
                continue
            allowed = _INERT_INFO if prim == root else {"specifier"}
            if set(spec.ListInfoKeys()) - allowed:
                return False
            if any(not name.startswith(f"{tokens.NAMESPACE}:") and name != "visibility" for name in spec.properties.keys()):
                return False
    return True


class CharacterSource:
    """A character (or the target) found on a stage."""

    def __init__(self, ref: StageRef, time: Usd.TimeCode, role: str, stage: Usd.Stage | None = None):
        """Open ``ref`` (or use ``stage``, already open, for prims composed on it)."""
        self.ref = ref
        self.role = role
        self.time = time
        self.stage = open_stage(ref.file) if stage is None else stage
        if ref.prim:
            if not Sdf.Path.IsValidPathString(ref.prim) or not Sdf.Path(ref.prim).IsAbsolutePath():
                raise StageError(f"{ref.file}: {ref.prim!r} is not a valid absolute prim path")
            root = self.stage.GetPrimAtPath(ref.prim)
            if not root or not root.IsValid():
                raise StageError(f"{ref.file}: no prim at {ref.prim}")
        else:
            root = self.stage.GetDefaultPrim()
            if not root:
                raise StageError(
                    f"{ref.file}: the stage has no defaultPrim; set one or name the character as {ref.file}:/Path/To/Character"
                )
        self.root = root
        self.name = ref.name or root.GetName()
        #: composition errors under the character (a missing sublayer, a cycle): a Mesh may
        #: still be found, but not the asset as authored; warnings, so --strict refuses them
        self.warnings = [f"{self.where()}: {e}" for e in composition_errors(self.stage, root.GetPath())]
        with quiet_native_stderr():  # composition queries re-report broken arcs
            self.meters_per_unit, self.up_axis = prim_units(self.stage, root)
        self.meshes: list[MeshSource] = []
        self.skin_notes: list[str] = []  # read_skin's, on skinned meshes posed by geomBindTransform
        self.conversion = np.eye(3)  # (3, 3) into the target's units and up axis (set_conversion)
        #: the files read, as they were: one changed on disk since must not be read from again
        #: (a crate file that a host opened is memory-mapped: changed in place, a Bus error)
        self.files = layer_signatures(self.stage)

    def changed_files(self) -> list[str]:
        """The files this character was read from that changed on disk since."""
        return [path for path, sig in self.files.items() if file_signature(path) != sig]

    def check_unchanged(self) -> None:
        """Raise InputsChanged when a file this character was read from changed on disk since."""
        changed = self.changed_files()
        if changed:
            raise InputsChanged(
                f"{changed[0]}: {self.role} {self.name!r}'s file changed on disk since it was read; it must be read again (restart the job)"
            )

    def read_templates(self) -> None:
        """Read what a result copies from these meshes (attributes, primvars) now, once."""
        for ms in self.meshes:
            ms.template = read_template(self.stage.GetPrimAtPath(ms.prim_path), self.time)

    def asset_ref(self) -> str:
        """Where this character's geometry comes from, as ``file[:/prim]`` (the prim left out
        when it is the file's defaultPrim): the same for a character named on the command line
        and for a recipe's prim that only references it (a reference or payload, with no
        opinions of its own but blendsynth's, kind, visibility and apiSchemas), so ``synth``
        and ``convert`` of its ``--save-recipe`` record the same inputs."""
        root = self.root
        local = set(self.stage.GetLayerStack(includeSessionLayers=True))
        arcs = [
            a
            for a in Usd.PrimCompositionQuery(root).GetCompositionArcs()
            if a.GetArcType() in (Pcp.ArcTypeReference, Pcp.ArcTypePayload) and a.GetIntroducingPrimPath() == root.GetPath()
        ]
        if len(arcs) == 1 and _only_inert_opinions(root, local):
            node = arcs[0].GetTargetNode()
            layer = node.layerStack.identifier.rootLayer
            if layer.realPath:
                prim = node.path.pathString
                return layer.realPath + ("" if layer.defaultPrim == prim.lstrip("/") else f":{prim}")
        default = self.stage.GetDefaultPrim()
        same = self.ref.prim is None or (default and default.GetPath() == root.GetPath())
        return os.path.realpath(self.ref.file) + ("" if same else f":{root.GetPath()}")

    def where(self, prim_path: str | None = None) -> str:
        return f"{self.ref.file}:{prim_path or self.root.GetPath()}"

    # -- units -------------------------------------------------------------------------
    @property
    def units(self) -> Units:
        return Units(meters_per_unit=self.meters_per_unit, up_axis=self.up_axis)

    def set_conversion(self, target: CharacterSource, convert: bool) -> None:
        """Match the target's units and up axis, or refuse."""
        self.conversion = unit_conversion(self.units, target.units, convert, self.ref.file, target.ref.file)

    # -- meshes ------------------------------------------------------------------------
    def mesh_prims(self) -> list[Usd.Prim]:
        """The Mesh prims under the character's root, its expressions' scope left out."""
        scope = self.root.GetPath().AppendChild(tokens.EXPRESSIONS_SCOPE)
        return [prim for prim in Usd.PrimRange(self.root) if not prim.GetPath().HasPrefix(scope) and prim.IsA(UsdGeom.Mesh)]

    def find_meshes(self) -> None:
        root_path = self.root.GetPath()
        found = self.mesh_prims()
        if not found:
            broken = composition_errors(self.stage, root_path)
            if broken:
                raise StageError(f"{self.where()}: {broken[0]} (fix the path; the prim has no Mesh without it)")
            raise StageError(f"{self.where()}: no Mesh under the {self.role} prim; point at the prim that holds the character's meshes")
        cache = UsdGeom.XformCache(self.time)
        for prim in found:
            rel = prim.GetPath().MakeRelativePath(root_path).pathString
            root_pts, topo, linear = read_mesh(self, prim, cache)
            self.meshes.append(MeshSource(rel_path=rel, prim_path=prim.GetPath().pathString, topology=topo, points=root_pts, linear=linear))
        self.meshes.sort(key=lambda s: s.rel_path)

    # -- skeleton and expressions (skin.py, shapes.py) -----------------------------------
    def read_skin(self) -> SkinSource | None:
        """The Skeleton the character's Meshes are bound to and their skin weights, or None if none
        is (``skin.read_skin``; its notes go to ``skin_notes``)."""
        return read_skin(self, self.skin_notes)

    def find_expressions(self) -> Expressions:
        """{expression: {mesh rel path: ShapeSource}} in authored order (``shapes.find_expressions``)."""
        return find_expressions(self)

    def joined_shape(self, starts: np.ndarray, expression: str, per_mesh: ShapesByMesh) -> tuple[np.ndarray, Mapping[str, np.ndarray]]:
        """(N, 3) one expression's offsets over all the character's meshes (``starts``: each mesh's first
        point in the concatenation; zero where a mesh lacks it), and {inbetween: (N, 3)} the same way."""
        off = np.zeros((int(starts[-1]), 3))
        inbetweens: dict[str, np.ndarray] = {}
        for i, ms in enumerate(self.meshes):
            if ms.rel_path not in per_mesh:
                continue
            shape, ibs = self.read_shape(ms, per_mesh[ms.rel_path], expression)
            sl = slice(int(starts[i]), int(starts[i + 1]))
            off[sl] = np.asarray(shape)
            for name, o in ibs.items():
                inbetweens.setdefault(name, np.zeros_like(off))[sl] = np.asarray(o)
        return off, inbetweens

    def read_shape(self, ms: MeshSource, src: ShapeSource, expression: str) -> tuple[Offsets, Mapping[str, Offsets]]:
        """One expression's offsets on one mesh and its inbetweens' (``shapes.read_shape``), from files
        unchanged since they were read."""
        self.check_unchanged()
        return read_shape(self, ms, src, expression)
