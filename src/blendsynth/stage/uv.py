"""A mesh's UVs as the images package wants them (what baking, previews and texture composition read)."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom

from ..errors import StageError
from ..geometry.topology import Topology
from ..images.maps import UVLayout
from ..images.raster import fan_triangles
from . import tokens


def uv_layout(prim: Usd.Prim, topology: Topology, where: str, name: str = tokens.UV_PRIMVAR) -> UVLayout:
    """The mesh's ``primvars:st`` (or ``name``) as UV points and triangles (vertex or faceVarying, indexed or not)."""
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
    if not pv or not pv.HasValue():
        raise StageError(f"{where}: the Mesh has no primvars:{name}; baking maps needs UVs (add them, or leave out --bake)")
    values = np.asarray(pv.Get(), dtype=np.float64).reshape(-1, 2)
    indices = np.asarray(pv.GetIndices(), dtype=np.int64) if pv.IsIndexed() else None
    corner_tris, _ = fan_triangles(topology.face_counts)
    interp = pv.GetInterpolation()
    uv = values if indices is None else values[indices]
    if interp in ("vertex", "varying"):
        if len(uv) != topology.n_points:
            raise StageError(f"{where}: primvars:st ({interp}) has {len(uv)} values for {topology.n_points} points")
        return UVLayout(uv, topology.face_indices[corner_tris], np.arange(topology.n_points))
    if interp == "faceVarying":
        if len(uv) != topology.face_indices.size:
            raise StageError(f"{where}: primvars:st (faceVarying) has {len(uv)} values for {topology.face_indices.size} face corners")
        return UVLayout(uv, corner_tris, topology.face_indices)
    raise StageError(f"{where}: primvars:st has {interp} interpolation; baking needs vertex or faceVarying UVs")
