"""The units and up axis a character is in, and the conversion into the target's (``--convert-units``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Pcp, Usd, UsdGeom

from ..errors import StageError
from .layer_data import JSONObject

#: Two metersPerUnit values closer than this (relative) are the same unit.
UNIT_RTOL = 1e-9


@dataclass(frozen=True)
class Units:
    """The metersPerUnit and upAxis a character (or a stage) is in."""

    meters_per_unit: float
    up_axis: str

    def to_json(self) -> JSONObject:
        return {"metersPerUnit": self.meters_per_unit, "upAxis": self.up_axis}


def units_problem(meters_per_unit: float | str, up_axis: str) -> str | None:
    """What is wrong with a layer's metersPerUnit / upAxis, or None."""
    try:
        mpu = float(meters_per_unit)
    except (TypeError, ValueError):
        return f"metersPerUnit is {meters_per_unit!r}, not a number"
    if not np.isfinite(mpu) or mpu <= 0:
        return f"metersPerUnit is {mpu:g}; it must be a positive number (0.01 for centimetres)"
    if str(up_axis) not in ("Y", "Z"):
        return f'upAxis is {up_axis!r}; USD allows only "Y" or "Z"'
    return None


def prim_units(stage: Usd.Stage, prim: Usd.Prim) -> tuple[float, str]:
    """metersPerUnit and upAxis that apply to a character prim.

    Layer metadata does not travel through references: a character brought
    into a stage by a reference or payload is in the units of the asset it
    comes from (its root layer's, or USD's fallbacks when it authors none),
    whatever the referencing stage says.
    """
    query = Usd.PrimCompositionQuery(prim)
    for arc in query.GetCompositionArcs():
        if arc.GetArcType() in (Pcp.ArcTypeReference, Pcp.ArcTypePayload):
            info = arc.GetTargetNode().layerStack.identifier.rootLayer.pseudoRoot
            mpu = info.GetInfo("metersPerUnit") if info.HasInfo("metersPerUnit") else UsdGeom.LinearUnits.centimeters
            up = str(info.GetInfo("upAxis")) if info.HasInfo("upAxis") else str(UsdGeom.GetFallbackUpAxis())
            return _checked_units(mpu, up, arc.GetTargetNode().layerStack.identifier.rootLayer.identifier)
    return _checked_units(UsdGeom.GetStageMetersPerUnit(stage), UsdGeom.GetStageUpAxis(stage), stage.GetRootLayer().identifier)


def _checked_units(mpu: float, up: str, layer: str) -> tuple[float, str]:
    bad = units_problem(mpu, up)
    if bad:
        raise StageError(f"{layer}: {bad}; fix the layer's metadata")
    return float(mpu), str(up)


def unit_conversion(mine: Units, target: Units, convert: bool, file: str, target_file: str) -> np.ndarray:
    """(3, 3) the linear map taking points in ``mine`` into ``target``'s units and up axis (row
    vectors: ``p @ m.T``); refused unless ``convert`` where they differ (``file`` is the character's,
    ``target_file`` the target's, for the message)."""
    scale = 1.0
    if abs(mine.meters_per_unit - target.meters_per_unit) > UNIT_RTOL * target.meters_per_unit:
        if not convert:
            raise StageError(
                f"{file}: metersPerUnit is {mine.meters_per_unit:g} but the target {target_file} uses "
                f"{target.meters_per_unit:g}; re-export in the same units or pass --convert-units"
            )
        scale = mine.meters_per_unit / target.meters_per_unit
    rot = np.eye(3)
    if mine.up_axis != target.up_axis:
        if not convert:
            raise StageError(
                f"{file}: upAxis is {mine.up_axis} but the target {target_file} uses {target.up_axis}; "
                "re-export with the same up axis or pass --convert-units"
            )
        # Y-up to Z-up: (x, y, z) -> (x, -z, y); Z-up to Y-up: the inverse
        yz = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
        rot = yz if mine.up_axis == "Y" else yz.T
    return scale * rot
