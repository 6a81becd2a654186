"""A character's expressions: UsdSkel blend shapes (with inbetweens) and plain Meshes under ``Expressions``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeAlias

import numpy as np
from pxr import Sdf, UsdGeom, UsdSkel

from ..errors import StageError
from ..geometry.topology import first_topology_difference
from ..model import SparseOffsets, repeated_index
from . import tokens
from .meshes import MeshSource, OnStage, read_mesh

_IDENTITY3 = np.eye(3)


def inbetween_weight_problem(name: str, weight: float | None) -> str | None:
    """What is wrong with an inbetween's weight for UsdSkel, or None (reading and ``validate`` share it)."""
    if weight is None:
        return f"inbetween {name!r} has no weight; UsdSkel needs one"
    w = float(weight)
    if not np.isfinite(w) or w in (0.0, 1.0):
        return f"inbetween {name!r} has weight {w:g}; UsdSkel needs a finite weight other than 0 and 1"
    return None


@dataclass(kw_only=True)
class ShapeSource:
    """Where one expression of one mesh lives: a BlendShape prim or a plain Mesh."""

    prim_path: str
    kind: str  # "blendshape" or "mesh"
    inbetweens: Mapping[str, float] = field(default_factory=dict)  # name -> weight
    has_normal_offsets: bool = False


#: One expression of a character: {mesh path relative to the root: where it lives}
ShapesByMesh: TypeAlias = Mapping[str, ShapeSource]
#: A character's expressions, in authored order: {expression: ShapesByMesh}
Expressions: TypeAlias = Mapping[str, ShapesByMesh]
#: One shape's offsets: (n, 3) dense, or the listed points only (a blend shape with pointIndices)
Offsets: TypeAlias = np.ndarray | SparseOffsets


def find_expressions(char: OnStage) -> Expressions:
    """{expression: {mesh rel path: ShapeSource}} in authored order: the Meshes' bound blend shapes,
    then the Meshes under the root's ``Expressions`` scope."""
    out: dict[str, dict[str, ShapeSource]] = {}
    for ms in char.meshes:
        _bound_blend_shapes(char, ms, out)
    scope = char.root.GetChild(tokens.EXPRESSIONS_SCOPE)
    if scope:
        single = len(char.meshes) == 1
        for child in scope.GetChildren():
            name = child.GetName()
            for ms in char.meshes:
                prim = child if single else char.stage.GetPrimAtPath(child.GetPath().AppendPath(Sdf.Path(ms.rel_path)))
                if not prim or not prim.IsA(UsdGeom.Mesh):
                    continue
                if ms.rel_path in out.get(name, {}):
                    raise StageError(
                        f"{char.where(prim.GetPath().pathString)}: expression {name!r} is both a blend shape and a Mesh "
                        f"under {tokens.EXPRESSIONS_SCOPE}; keep one"
                    )
                out.setdefault(name, {})[ms.rel_path] = ShapeSource(prim_path=prim.GetPath().pathString, kind="mesh")
    return out


def _bound_blend_shapes(char: OnStage, ms: MeshSource, out: dict[str, dict[str, ShapeSource]]) -> None:
    """Add one Mesh's ``skel:blendShapes`` (their inbetweens' names and weights) to ``out``."""
    binding = UsdSkel.BindingAPI(char.stage.GetPrimAtPath(ms.prim_path))
    names_attr = binding.GetBlendShapesAttr()
    if not names_attr.HasAuthoredValue():
        return
    names = names_attr.Get()
    targets = binding.GetBlendShapeTargetsRel().GetTargets()
    if len(names) != len(targets):
        raise StageError(
            f"{char.where(ms.prim_path)}: skel:blendShapes has {len(names)} names but skel:blendShapeTargets "
            f"has {len(targets)} targets; they must pair up one to one"
        )
    for name, target in zip(names, targets):
        bs_prim = char.stage.GetPrimAtPath(target)
        if not bs_prim or not bs_prim.IsA(UsdSkel.BlendShape):
            raise StageError(f"{char.where(ms.prim_path)}: blend shape {name!r} targets {target}, which is not a BlendShape prim")
        bs = UsdSkel.BlendShape(bs_prim)
        ibs = {}
        for ib in bs.GetInbetweens():
            ib_name, w = ib.GetAttr().GetBaseName(), ib.GetWeight()
            bad = inbetween_weight_problem(ib_name, w)
            if bad:
                raise StageError(f"{char.where(str(target))}: {bad} (fix the asset)")
            ibs[ib_name] = float(w)
        src = ShapeSource(
            prim_path=str(target), kind="blendshape", inbetweens=ibs, has_normal_offsets=bs.GetNormalOffsetsAttr().HasAuthoredValue()
        )
        if ms.rel_path in out.setdefault(str(name), {}):
            raise StageError(f"{char.where(ms.prim_path)}: blend shape {name!r} is bound twice")
        out[str(name)][ms.rel_path] = src


def read_shape(char: OnStage, ms: MeshSource, src: ShapeSource, expression: str) -> tuple[Offsets, Mapping[str, Offsets]]:
    """Offsets (n, 3) in root space of one expression on one mesh, and its inbetweens' offsets
    (``SparseOffsets`` for a blend shape with pointIndices, else arrays)."""
    n = ms.topology.n_points
    where = char.where(src.prim_path)
    if src.kind == "mesh":
        root_pts, topo, _ = read_mesh(char, char.stage.GetPrimAtPath(src.prim_path), UsdGeom.XformCache(char.time))
        diff = first_topology_difference(ms.topology, topo)
        if diff:
            raise StageError(f"{where}: expression {expression!r} does not have the topology of {ms.rel_path}: {diff}")
        return root_pts - ms.points, {}
    bs = UsdSkel.BlendShape(char.stage.GetPrimAtPath(src.prim_path))
    idx_value = bs.GetPointIndicesAttr().Get()
    indices = None if idx_value is None or len(idx_value) == 0 else np.asarray(idx_value, dtype=np.int64)
    if indices is not None and (indices.min() < 0 or indices.max() >= n):
        bad = int(indices[(indices < 0) | (indices >= n)][0])
        raise StageError(f"{where}: pointIndices holds {bad}, outside 0..{n - 1} of {ms.rel_path}")
    twice = repeated_index(indices)
    if twice is not None:
        raise StageError(f"{where}: pointIndices lists point {twice} more than once (UsdSkel would add its offsets); list each point once")
    identity = np.array_equal(ms.linear, _IDENTITY3)

    def expand(value: Sequence[Sequence[float]] | None, what: str) -> Offsets:
        if value is None:
            raise StageError(f"{where}: {what} has no offsets")
        off = np.array(value, dtype=np.float64).reshape(-1, 3)  # owned: never a view of the Vt array
        want = n if indices is None else len(indices)
        if len(off) != want:
            has = "pointIndices" if indices is not None else "points in the mesh"
            raise StageError(f"{where}: {what} has {len(off)} offsets but there are {want} {has}")
        if not np.isfinite(off).all():
            raise StageError(f"{where}: {what} has offsets that are not finite")
        if not identity:  # on the listed points only (x @ I is x: skipping it changes no bit)
            off = off @ ms.linear
        # with pointIndices, only the listed points: no (n, 3) array of zeros per shape
        return off if indices is None else SparseOffsets.checked_by_caller(n, indices, off)  # checked above

    offsets = expand(bs.GetOffsetsAttr().Get(), f"blend shape {expression!r}")
    inbetweens = {}
    for name in src.inbetweens:  # found (and checked) by find_expressions; GetInbetweens() lists every property again
        inbetweens[name] = expand(bs.GetInbetween(name).GetOffsets(), f"inbetween {name!r} of {expression!r}")
    return offsets, inbetweens
