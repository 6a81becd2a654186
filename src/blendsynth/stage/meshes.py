"""A character's Meshes as read: points in the character root's space (and the target's units), the
topology, and what a result copies from its template character."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeAlias

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from ..errors import StageError
from ..geometry.topology import Topology
from ..model import unusable_points

#: Mesh attributes a result copies from its template character (topology and how it subdivides).
TEMPLATE_ATTRIBUTES = (
    "faceVertexCounts",
    "faceVertexIndices",
    "holeIndices",
    "orientation",
    "doubleSided",
    "subdivisionScheme",
    "interpolateBoundary",
    "faceVaryingLinearInterpolation",
    "triangleSubdivisionRule",
    "cornerIndices",
    "cornerSharpnesses",
    "creaseIndices",
    "creaseLengths",
    "creaseSharpnesses",
)

#: A value as USD reads and writes it (``Usd.Attribute.Get``/``Set``): a bool, a number, a token or
#: string, or a Vt array or Gf vector/matrix (sequences). pxr has no type stubs, so this names the
#: kinds for a reader; the checker sees pxr's values as untyped.
UsdValue: TypeAlias = bool | int | float | str | Sequence["UsdValue"]


@dataclass(kw_only=True)
class PrimvarValue:
    """One primvar as read: name (without ``primvars:``), type, interpolation, element size, value, indices."""

    name: str
    type_name: Sdf.ValueTypeName
    interpolation: str
    element_size: int
    value: UsdValue
    indices: UsdValue | None = None  # an int array, for an indexed primvar


@dataclass
class MeshTemplate:
    """What a result copies from its template character's Mesh, read once (never later from its file)."""

    attributes: Mapping[str, UsdValue]  # TEMPLATE_ATTRIBUTES that have a value
    primvars: list[PrimvarValue]


@dataclass(kw_only=True)
class MeshSource:
    """One Mesh of a character, its points in the character root's space."""

    rel_path: str
    prim_path: str
    topology: Topology
    points: np.ndarray
    linear: np.ndarray  # (3, 3) applied to offsets: root-space transform times unit conversion
    template: MeshTemplate | None = None  # read by CharacterSource.read_templates (the template character only)


def owned(value: UsdValue) -> UsdValue:
    """A value read from a stage, copied out of the file: USD hands crate-file arrays out
    zero-copy (views of the memory-mapped file), and a file changed or truncated in place
    then turns into garbage or a Bus error under them."""
    array: Any = value  # (a Vt array, when it is one: pxr has no type stubs)
    if hasattr(array, "FromNumpy"):
        return type(array).FromNumpy(np.array(array))
    if type(array).__name__.endswith("Array"):  # token and string arrays: element by element
        return type(array)(list(array))
    return value


class OnStage(Protocol):
    """What the mesh, skin and shape readers need of a character found on a stage (``read.CharacterSource``)."""

    stage: Usd.Stage
    root: Usd.Prim
    time: Usd.TimeCode
    meshes: list[MeshSource]
    conversion: np.ndarray  # (3, 3) into the target's units and up axis (row vectors: p @ conversion.T)

    def where(self, prim_path: str | None = None) -> str: ...


def read_template(prim: Usd.Prim, time: Usd.TimeCode) -> MeshTemplate:
    """What a result copies from one Mesh (its TEMPLATE_ATTRIBUTES and authored primvars), owned."""
    attrs = {}
    for name in TEMPLATE_ATTRIBUTES:
        attr = prim.GetAttribute(name)
        if attr and attr.HasValue():
            attrs[name] = owned(attr.Get(time))
    primvars = []
    for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithAuthoredValues():
        primvars.append(
            PrimvarValue(
                name=pv.GetPrimvarName(),
                type_name=pv.GetTypeName(),
                interpolation=pv.GetInterpolation(),
                element_size=pv.GetElementSize(),
                value=owned(pv.Get(time)),
                indices=owned(pv.GetIndices(time)) if pv.IsIndexed() else None,
            )
        )
    return MeshTemplate(attrs, primvars)


def read_mesh(char: OnStage, prim: Usd.Prim, cache: UsdGeom.XformCache) -> tuple[np.ndarray, Topology, np.ndarray]:
    """A Mesh's points in the root's space (and target units), its topology, and the
    linear map that takes its offsets there."""
    path = prim.GetPath().pathString
    mesh = UsdGeom.Mesh(prim)
    m = np.array(cache.ComputeRelativeTransform(prim, char.root)[0], dtype=np.float64)  # p' = p @ m[:3,:3] + m[3,:3]
    pts = read_points(char, mesh.GetPointsAttr(), path)
    counts = mesh.GetFaceVertexCountsAttr().Get(char.time)
    indices = mesh.GetFaceVertexIndicesAttr().Get(char.time)
    if counts is None or indices is None:
        raise StageError(f"{char.where(path)}: the Mesh has no faceVertexCounts/faceVertexIndices")
    try:
        topo = Topology.from_faces(np.asarray(counts), np.asarray(indices), len(pts))
    except Exception as e:
        raise StageError(f"{char.where(path)}: {e}") from None
    linear = m[:3, :3] @ char.conversion.T
    return (pts @ m[:3, :3] + m[3, :3]) @ char.conversion.T, topo, linear


def read_points(char: OnStage, attr: Usd.Attribute, prim_path: str) -> np.ndarray:
    """(n, 3) a Mesh's points at the character's time, as authored (its own space), all finite."""
    value = attr.Get(char.time)
    if value is None:
        samples = attr.GetTimeSamples()
        if samples and char.time.IsDefault():
            raise StageError(
                f"{char.where(prim_path)}: points are only time-sampled (frames {samples[0]:g} to {samples[-1]:g}); pass --time FRAME"
            )
        raise StageError(f"{char.where(prim_path)}: the Mesh has no points")
    pts = np.asarray(value, dtype=np.float64).reshape(-1, 3)
    problem = unusable_points(pts)
    if problem is not None:
        text, guess = problem
        raise StageError(f"{char.where(prim_path)}: {text}; {guess}fix the asset")
    return pts
